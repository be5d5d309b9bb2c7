#pragma once
/// @file
/// A study's runs spread over the processes of an MPI job (`mpirun -n K gpmpc run ...
/// --runs N`, or `srun`), with work handed out dynamically: every worker thread of every
/// rank asks rank 0 for the next run when it is free. Rank 0 serves the requests on its
/// main thread, runs items on its own worker threads too, and gathers every result.
///
/// Plain bytes cross the wire: the caller serialises its results. Built only with MPI
/// (the CMake option GPMPC_WITH_MPI, ON when MPI is found); without it, launched()
/// is false and a study runs in one process.

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

namespace gpmpc::mpi {

/// Whether this process was started by an MPI launcher (Open MPI's mpirun, or a PMI /
/// PMIx launcher such as Slurm's srun) and gpmpc was built with MPI.
[[nodiscard]] bool launched();

/// MPI for the lifetime of one study: MPI_Init_thread (MPI_THREAD_SERIALIZED) and
/// MPI_Finalize. Throws Error(bad_argument) when gpmpc was built without MPI.
class Session {
 public:
  Session();
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  [[nodiscard]] int rank() const noexcept { return rank_; }
  [[nodiscard]] int size() const noexcept { return size_; }

  /// Runs work(i) once for every i in [0, count), on `jobs` threads per rank, each
  /// thread taking the next i when it is free. On rank 0 returns every result, indexed
  /// by i (calling `on_result(i, result)` on rank 0 as each arrives, from several
  /// threads); on the other ranks returns an empty vector. Collective: every rank calls
  /// it with the same count.
  /// `ran_on`, on rank 0: the rank that ran each item.
  std::vector<std::string> distribute(std::size_t count, long jobs, const std::function<std::string(std::size_t)>& work,
                                      const std::function<void(std::size_t, const std::string&)>& on_result,
                                      std::vector<int>* ran_on = nullptr);

  /// Rank 0's exit code to every rank (so that a failed study fails every process).
  [[nodiscard]] int broadcast(int value) const;

 private:
  int rank_ = 0;
  int size_ = 1;
};

}  // namespace gpmpc::mpi
