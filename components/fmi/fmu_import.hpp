#pragma once
/// @file
/// FMUs made elsewhere (or by `gpmpc export`) as components of the master algorithm.
///
/// load_fmu() unpacks the archive into a private temporary directory (fmu_archive.hpp:
/// no absolute paths, '..' or links), parses modelDescription.xml with libxml2 (no
/// network, no entity expansion, no DOCTYPE), dlopens the binary for this platform
/// (binaries/linux64 for FMI 2.0, binaries/x86_64-linux for FMI 3.0) and instantiates
/// it for co-simulation. The result is a Component whose variables are the FMU's
/// (Real/Float64, Integer/Int32, Boolean, String; FMI 3's `time` is left out), so
/// connections, recording and `gpmpc describe` treat it like a native one. Outputs
/// that list dependencies on inputs are direct feedthrough for the master's ordering.
///
/// A status other than OK from the FMU throws Error(fmi_error) naming the FMU, the
/// instance, the function, the time and the messages the FMU logged; warnings go to
/// stderr and the run continues.

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

#include "components/component.hpp"

namespace gpmpc::fmi {

/// Throws Error(fmi_error) naming `fmu` and what is wrong with it.
std::unique_ptr<Component> load_fmu(const std::filesystem::path& fmu, const std::string& instance_name);

/// Parses the text of a modelDescription.xml as load_fmu does, without an archive or a
/// binary (for the fuzz target and tests). Returns the number of variables the importer
/// would declare; throws Error(fmi_error) naming `source` and the line.
std::size_t parse_model_description(std::string_view text, const std::string& source);

}  // namespace gpmpc::fmi
