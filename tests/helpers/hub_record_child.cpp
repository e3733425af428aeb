// The child of the recorder's kill -9 test: records the deterministic frame
// stream to argv[1] (argv[2] nodes at argv[3] Hz) and prints each tick it
// has handed to the recorder, until it is killed. Frame time runs 10 times
// faster than the wall clock so that the test takes well under a second of
// frame time per 0.1 s.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <thread>

#include "hub_frames.hpp"
#include "mimu/hub/recording/recorder.hpp"

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: hub_record_child FILE NODES RATE_HZ\n");
    return 2;
  }
  try {
    const auto nodes = static_cast<std::size_t>(std::strtoul(argv[2], nullptr, 10));
    const double rate = std::strtod(argv[3], nullptr);
    mimu::hub::RecorderOptions opt;
    opt.path = argv[1];
    opt.nodes = mimu::hub::testing::test_nodes(nodes);
    opt.metadata = {{"test", "kill -9"}};
    mimu::hub::Recorder rec(opt);
    for (std::uint64_t tick = 0;; ++tick) {
      rec.write(mimu::hub::testing::test_frame(tick, nodes, rate));
      std::printf("%llu\n", static_cast<unsigned long long>(tick));
      std::fflush(stdout);
      if (tick % 10 == 9) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hub_record_child: %s\n", e.what());
    return 1;
  }
}
