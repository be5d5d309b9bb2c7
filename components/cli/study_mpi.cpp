#include "components/cli/study_mpi.hpp"

#include <cstdlib>

#include "components/error.hpp"

#ifdef GPMPC_HAVE_MPI
#include <mpi.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <limits>
#include <mutex>
#include <thread>
#endif

namespace gpmpc::mpi {

bool launched() {
#ifdef GPMPC_HAVE_MPI
  // Open MPI's mpirun, and PMI / PMIx launchers (Slurm's srun, Hydra).
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_SIZE", "PMI_RANK"}) {
    if (const char* v = std::getenv(name); v != nullptr && *v != '\0') return true;
  }
#endif
  return false;
}

#ifdef GPMPC_HAVE_MPI

namespace {

constexpr int kRequest = 1;  // worker -> rank 0: [finished item, its result], asking for the next
constexpr int kReply = 2;    // rank 0 -> worker: the next item, or kNone
constexpr int kDone = 3;     // worker rank -> rank 0: all its threads have stopped
constexpr std::uint64_t kNone = std::numeric_limits<std::uint64_t>::max();

void check(int code, const char* call) {
  if (code != MPI_SUCCESS) throw Error(ErrorCode::io_error, std::string("MPI: ") + call + " failed");
}

}  // namespace

Session::Session() {
  int provided = 0;
  check(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_SERIALIZED, &provided), "MPI_Init_thread");
  if (provided < MPI_THREAD_SERIALIZED) {
    MPI_Finalize();
    throw Error(ErrorCode::io_error, "MPI: this MPI library does not allow calls from more than one thread "
                                     "(MPI_THREAD_SERIALIZED), which a study's worker threads need");
  }
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
}

Session::~Session() { MPI_Finalize(); }

int Session::broadcast(int value) const {
  MPI_Bcast(&value, 1, MPI_INT, 0, MPI_COMM_WORLD);
  return value;
}

std::vector<std::string> Session::distribute(std::size_t count, long jobs,
                                             const std::function<std::string(std::size_t)>& work,
                                             const std::function<void(std::size_t, const std::string&)>& on_result,
                                             std::vector<int>* ran_on) {
  const auto threads = static_cast<std::size_t>(std::max(1L, jobs));
  if (rank_ == 0) {
    std::vector<std::string> results(count);
    if (ran_on != nullptr) ran_on->assign(count, 0);
    std::atomic<std::size_t> next{0};
    auto take = [&]() -> std::uint64_t {
      const std::size_t i = next++;
      return i < count ? static_cast<std::uint64_t>(i) : kNone;
    };
    // Rank 0's own workers take items without MPI; only this thread calls MPI.
    std::vector<std::thread> pool;
    for (std::size_t t = 0; t < threads; ++t) {
      pool.emplace_back([&] {
        for (auto i = take(); i != kNone; i = take()) {
          results[i] = work(i);
          on_result(i, results[i]);
        }
      });
    }
    int done = 0;
    std::vector<char> buffer;
    while (done < size_ - 1) {
      int flag = 0;
      MPI_Status status;
      check(MPI_Iprobe(MPI_ANY_SOURCE, MPI_ANY_TAG, MPI_COMM_WORLD, &flag, &status), "MPI_Iprobe");
      if (flag == 0) {
        // Polling, not a blocking probe: Open MPI's blocking calls spin, and would take
        // a core from the workers. A request waits at most this long.
        std::this_thread::sleep_for(std::chrono::microseconds(200));
        continue;
      }
      int bytes = 0;
      MPI_Get_count(&status, MPI_BYTE, &bytes);
      buffer.resize(static_cast<std::size_t>(std::max(bytes, 1)));
      check(MPI_Recv(buffer.data(), bytes, MPI_BYTE, status.MPI_SOURCE, status.MPI_TAG, MPI_COMM_WORLD,
                     MPI_STATUS_IGNORE),
            "MPI_Recv");
      if (status.MPI_TAG == kDone) {
        ++done;
        continue;
      }
      std::uint64_t finished = kNone;
      if (bytes < static_cast<int>(sizeof finished)) throw Error(ErrorCode::io_error, "MPI: a malformed request");
      std::memcpy(&finished, buffer.data(), sizeof finished);
      if (finished != kNone) {
        if (finished >= count) throw Error(ErrorCode::io_error, "MPI: a result for an item out of range");
        results[finished].assign(buffer.data() + sizeof finished, buffer.data() + bytes);
        if (ran_on != nullptr) (*ran_on)[finished] = status.MPI_SOURCE;
        on_result(finished, results[finished]);
      }
      std::uint64_t reply = take();
      check(MPI_Send(&reply, 1, MPI_UINT64_T, status.MPI_SOURCE, kReply, MPI_COMM_WORLD), "MPI_Send");
    }
    for (auto& t : pool) t.join();
    return results;
  }

  // Another rank: each worker thread sends its last result with the request for its
  // next item; the lock makes the send and its reply one exchange (MPI_THREAD_SERIALIZED).
  std::mutex mpi_mutex;
  auto exchange = [&](std::uint64_t finished, const std::string& result) {
    std::string message(sizeof finished, '\0');
    std::memcpy(message.data(), &finished, sizeof finished);
    message += result;
    const std::lock_guard lock(mpi_mutex);
    check(MPI_Send(message.data(), static_cast<int>(message.size()), MPI_BYTE, 0, kRequest, MPI_COMM_WORLD), "MPI_Send");
    std::uint64_t next = kNone;
    check(MPI_Recv(&next, 1, MPI_UINT64_T, 0, kReply, MPI_COMM_WORLD, MPI_STATUS_IGNORE), "MPI_Recv");
    return next;
  };
  std::vector<std::thread> pool;
  for (std::size_t t = 0; t < threads; ++t) {
    pool.emplace_back([&] {
      for (auto i = exchange(kNone, {}); i != kNone;) {
        const auto result = work(static_cast<std::size_t>(i));
        i = exchange(i, result);
      }
    });
  }
  for (auto& t : pool) t.join();
  check(MPI_Send(nullptr, 0, MPI_BYTE, 0, kDone, MPI_COMM_WORLD), "MPI_Send");
  return {};
}

#else

Session::Session() {
  throw Error(ErrorCode::bad_argument, "this gpmpc was built without MPI (configure with -DGPMPC_WITH_MPI=ON "
                                       "and Open MPI's libopenmpi-dev installed)");
}
Session::~Session() = default;
int Session::broadcast(int value) const { return value; }
std::vector<std::string> Session::distribute(std::size_t, long, const std::function<std::string(std::size_t)>&,
                                             const std::function<void(std::size_t, const std::string&)>&,
                                             std::vector<int>*) {
  return {};
}

#endif

}  // namespace gpmpc::mpi
