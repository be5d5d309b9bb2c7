#pragma once
/// @file
/// The GP model file: everything needed to predict, in XML, reals in their shortest
/// round-trip form so that write -> read is bit-exact.
///
///   <gp_model format="gpmpc-gp/1" scaling="minmax" kind="full" period="0.01">
///     <trained_with points="170" restarts="6" .../>           optional: train's options
///     <input name="x" offset="..." scale="..."/>              one per input, in order
///     <target name="d_x" offset="..." scale="..."
///             log_signal_std="..." log_noise_std="...">       one per target, in order
///       <log_lengthscale>l_1 ... l_D</log_lengthscale>
///       <linear_mean>w_1 ... w_D</linear_mean>               optional, in every target or
///     </target>                                               none: the linear prior mean
///     <training_inputs rows="n">row 1 values ...              n rows of D physical values
///     </training_inputs>
///     <training_targets rows="n"> ... </training_targets>      n rows of E physical values
///     <inducing_inputs rows="m"> ... </inducing_inputs>        kind="sparse" only: m rows of
///   </gp_model>                                                D physical values (sparse.hpp)
///
/// physical = offset + scale * scaled; hyperparameters are those of the scaled GPs.
/// `period` (optional) is the sample period [s] the targets are differences over.
/// `kind` is "full" (also when absent) or "sparse", a VFE model on the inducing inputs.
/// `<linear_mean>` holds W_a in scaled units: the scaled target's prior mean is
/// W_a^T x_s (GpModel's linear_mean; zeros for a target without one).
/// `<trained_with>` (optional, one at most) holds the options `train` was given, one
/// attribute each, as metadata (GpModel::training_options).
/// `<training>` (optional, in every target or none) is how its training ended
/// (GpModel::TrainingReport); its `evidence_rows`, when present, is the number of rows
/// the hyperparameters and the scaling were fitted on, other rows than the training
/// rows the GP is conditioned on (`train --hyper-points`).
/// Files are parsed without network access and with DOCTYPEs rejected.

#include <filesystem>

#include "controllers/gp/gp_model.hpp"

namespace gpmpc::gp {

void write_model(const GpModel& model, const std::filesystem::path& path);
/// Throws Error(bad_model_file) naming the file and line of a problem.
GpModel read_model(const std::filesystem::path& path);
/// Either form: the XML above or its text twin (model_text.hpp), told apart by the
/// text's header line.
GpModel read_model_file(const std::filesystem::path& path);

}  // namespace gpmpc::gp
