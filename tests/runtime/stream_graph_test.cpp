// StreamGraph without datasets, models or GL: fake stages around the real
// sync and gate, a simulated pipeline clock, and sources that emit frames as
// fast as the test wants. What is asserted is the graph's own behaviour:
// order, latest-frame drops by reason, backpressure, a throwing stage, stop,
// and the background re-sampling. Nothing here reads a wall clock.
#include "facestream/runtime/stream_graph.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <deque>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>

#include "facestream/runtime/sync_stage.h"
#include "../../runtime/graph/src/stream_stages.h"

namespace facestream::stream {
namespace {

constexpr std::int64_t kPeriodNs = 33'333'333;  // 30 fps

/// The pipeline clock of a test: simulated nanoseconds, moved only by the
/// test's stages (frames arrive at their capture time on it).
class SimClock {
 public:
  std::int64_t now() const { return now_.load(); }
  void set(std::int64_t t) { now_.store(t); }
  ClockFn fn() { return [this] { return now(); }; }

 private:
  std::atomic<std::int64_t> now_{0};
};

/// Blocks until `ready()` or a generous bound (a hung graph fails the test
/// instead of hanging CI); returns ready().
bool wait_until(const std::function<bool()>& ready) {
  for (int i = 0; i < 60'000 && !ready(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  return ready();
}

/// `frames` frames per camera at 30 fps on the simulated clock, cameras
/// interleaved; `skip(camera, index)` leaves a frame out; `endless` repeats
/// until stop.
class FakeSource final : public FrameSource {
 public:
  FakeSource(std::size_t cameras, std::uint64_t frames, bool paced) : cameras_(cameras), frames_(frames), paced_(paced) {}
  std::function<bool(std::size_t, std::uint64_t)> skip;
  bool endless = false;
  std::atomic<bool> finished{false};

  void run(const std::function<void(SourceEvent)>& emit, const std::atomic<bool>& stop) override {
    for (std::uint64_t i = 0; (endless || i < frames_) && !stop.load(); ++i) {
      for (std::size_t c = 0; c < cameras_; ++c) {
        if (skip && skip(c, i)) continue;
        PipelineCameraFrame f;
        f.camera = c;
        f.frame_index = i;
        f.capture_ns = static_cast<std::int64_t>(i) * kPeriodNs;
        f.arrival_ns = f.capture_ns;  // the simulated clock is moved by the stages alone
        emit({c, std::move(f)});
      }
      // An endless source is a live camera: it yields so that the graph
      // keeps up instead of dropping almost everything.
      if (endless) std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    for (std::size_t c = 0; c < cameras_; ++c) emit({c, std::nullopt});
    finished.store(true);
  }
  std::vector<std::size_t> cameras() const override {
    std::vector<std::size_t> c(cameras_);
    for (std::size_t i = 0; i < cameras_; ++i) c[i] = i;
    return c;
  }
  bool paced() const override { return paced_; }

 private:
  std::size_t cameras_;
  std::uint64_t frames_;
  bool paced_;
};

/// A set stage that records the sets it saw, and the gate's fill while it
/// worked; `body` may throw or wait.
class RecordingStage final : public SetStage {
 public:
  explicit RecordingStage(const InFlightGate* gate = nullptr) : gate_(gate) {}
  std::function<void(Packet&)> body;

  void process(Packet& set) override {
    {
      std::lock_guard lock(mutex_);
      seen_.push_back(set.frame.set_index);
      if (gate_) max_in_flight_ = std::max(max_in_flight_, gate_->in_flight());
    }
    if (body) body(set);
  }
  std::vector<std::uint64_t> seen() const {
    std::lock_guard lock(mutex_);
    return seen_;
  }
  std::size_t max_in_flight() const {
    std::lock_guard lock(mutex_);
    return max_in_flight_;
  }

 private:
  const InFlightGate* gate_;
  mutable std::mutex mutex_;
  std::vector<std::uint64_t> seen_;
  std::size_t max_in_flight_ = 0;
};

/// The render stage's shape: a thread of its own, jobs in submission order.
class FakeRender final : public AsyncSetStage {
 public:
  std::function<void(Packet&)> body;  ///< runs on the render thread; may throw

  FakeRender() : thread_([this] { loop(); }) {}
  ~FakeRender() override {
    {
      std::lock_guard lock(mutex_);
      quit_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }
  void submit(PacketPtr set, Done done) override {
    {
      std::lock_guard lock(mutex_);
      jobs_.emplace_back(std::move(set), std::move(done));
    }
    cv_.notify_all();
  }

 private:
  void loop() {
    std::unique_lock lock(mutex_);
    for (;;) {
      cv_.wait(lock, [&] { return quit_ || !jobs_.empty(); });
      if (jobs_.empty()) return;
      auto [set, done] = std::move(jobs_.front());
      jobs_.pop_front();
      lock.unlock();
      std::exception_ptr error;
      try {
        if (body) body(*set);
      } catch (...) {
        error = std::current_exception();
      }
      done(std::move(set), 1'000'000, error);
      lock.lock();
    }
  }

  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<std::pair<PacketPtr, Done>> jobs_;
  bool quit_ = false;
  std::thread thread_;
};

/// Re-sampling stand-in: pending after every set the weights stage marks.
class FakeResample final : public BackgroundStage {
 public:
  std::function<void()> body;  ///< one pass; runs on the background thread
  std::atomic<bool> pending{false};
  std::atomic<int> passes{0}, running{0}, overlapped{0};
  std::atomic<std::thread::id> pass_thread{};

  bool has_pending() const override { return pending.load(); }
  bool process() override {
    if (!pending.exchange(false)) return false;
    if (running.fetch_add(1) > 0) overlapped.fetch_add(1);
    pass_thread.store(std::this_thread::get_id());
    if (body) body();
    running.fetch_sub(1);
    passes.fetch_add(1);
    return true;
  }
};

/// A graph of fakes around the real SyncStage and InFlightGate.
struct Rig {
  explicit Rig(std::size_t cameras, std::uint64_t frames, bool paced, std::size_t max_in_flight = 2)
      : gate(max_in_flight),
        source(cameras, frames, paced),
        sync(cameras, kPeriodNs / 2, 3 * kPeriodNs, metrics),
        track(&gate),
        head(&gate),
        weights(&gate),
        sink(&gate) {}

  void run(const std::atomic<bool>* external_stop = nullptr, StageHook hook = {}, bool with_resample = false) {
    StreamUnits u;
    u.sources = {&source};
    u.sync = &sync;
    u.track = &track;
    u.head = &head;
    u.weights = &weights;
    u.resample = with_resample ? &resample : nullptr;
    u.render = &render;
    u.sink = &sink;
    StreamGraphConfig c;
    c.resample_min_interval_ns = 0;
    c.resample_nice = 0;
    c.heap_trim_interval_s = 0;
    graph = std::make_unique<StreamGraph>(u, c, gate, graph_stop, metrics, clock.fn(), std::move(hook));
    graph->run(external_stop);
  }

  SimClock clock;
  PipelineMetrics metrics;
  InFlightGate gate;
  std::atomic<bool> graph_stop{false};  // the graph's own stop flag
  FakeSource source;
  SyncStage sync;
  RecordingStage track, head, weights, sink;
  FakeResample resample;
  FakeRender render;
  std::unique_ptr<StreamGraph> graph;
};

std::vector<std::uint64_t> iota(std::uint64_t n) {
  std::vector<std::uint64_t> v(n);
  for (std::uint64_t i = 0; i < n; ++i) v[i] = i;
  return v;
}

TEST(StreamGraph, APacedSourceGetsEverySetThroughInOrderWithinTheGate) {
  Rig rig(2, 60, /*paced=*/true, /*max_in_flight=*/2);
  rig.run();
  EXPECT_EQ(rig.sink.seen(), iota(60));
  EXPECT_EQ(rig.track.seen(), iota(60));
  EXPECT_EQ(rig.head.seen(), iota(60));
  EXPECT_EQ(rig.weights.seen(), iota(60));
  EXPECT_EQ(rig.metrics.total_drops(), 0u) << "a paced source waits at the gate instead of losing sets";
  EXPECT_EQ(rig.metrics.frames_done(), 60u);
  EXPECT_EQ(rig.graph->sets_in(), 60u);
  for (const RecordingStage* s : {&rig.track, &rig.head, &rig.weights, &rig.sink}) EXPECT_LE(s->max_in_flight(), 2u);
  EXPECT_EQ(rig.gate.in_flight(), 0u);
  EXPECT_EQ(rig.sync.frames(0), 60u);
  EXPECT_EQ(rig.sync.frames(1), 60u);
}

TEST(StreamGraph, EveryStageSeesTheSetsInAdmissionOrderWhateverTheirTimings) {
  // Stages of uneven, varying cost with three sets in flight: TBB's serial
  // nodes alone let a set overtake another here (seen in this test before
  // the sequencers).
  Rig rig(2, 120, /*paced=*/true, /*max_in_flight=*/3);
  const auto nap = [](std::uint64_t set, std::uint64_t salt) {
    std::this_thread::sleep_for(std::chrono::microseconds(((set * 7 + salt) % 5) * 150));
  };
  rig.track.body = [&](Packet& p) { nap(p.frame.set_index, 1); };
  rig.weights.body = [&](Packet& p) { nap(p.frame.set_index, 3); };
  rig.render.body = [&](Packet& p) { nap(p.frame.set_index, 2); };
  rig.sink.body = [&](Packet& p) { nap(p.frame.set_index, 4); };
  rig.run();
  for (const RecordingStage* s : {&rig.track, &rig.head, &rig.weights, &rig.sink}) EXPECT_EQ(s->seen(), iota(120));
  EXPECT_LE(rig.sink.max_in_flight(), 3u);
}

TEST(StreamGraph, AFullGraphDropsNewSetsAsInFlightLimitInsteadOfQueueing) {
  // A live source (not paced) and a tracker stuck on the first set: two sets
  // fill the gate, every later one is dropped whole, counted per frame.
  Rig rig(2, 40, /*paced=*/false, /*max_in_flight=*/2);
  rig.track.body = [&](Packet& p) {
    if (p.frame.set_index == 0) {
      ASSERT_TRUE(wait_until([&] { return rig.graph->sets_in() == 40; }));
    }
  };
  rig.run();
  EXPECT_EQ(rig.sink.seen(), (std::vector<std::uint64_t>{0, 1}));
  const auto drops = rig.metrics.drops();
  EXPECT_EQ(drops.at("in_flight_limit"), 38u * 2);
  EXPECT_EQ(drops.size(), 1u);
  EXPECT_LE(rig.sink.max_in_flight(), 2u);
  EXPECT_EQ(rig.gate.in_flight(), 0u);
}

TEST(StreamGraph, FramesWithoutAPartnerAreDroppedAsSyncUnmatched) {
  Rig rig(2, 30, /*paced=*/true);
  rig.source.skip = [](std::size_t camera, std::uint64_t i) { return camera == 1 && (i == 10 || i == 20); };
  rig.run();
  const auto drops = rig.metrics.drops();
  EXPECT_EQ(drops.at("sync_unmatched"), 2u);
  EXPECT_EQ(drops.size(), 1u);
  EXPECT_EQ(rig.sink.seen(), iota(28));
}

TEST(StreamGraph, AThrowingStageDropsOnlyItsSetAndGivesItsSlotBack) {
  Rig rig(1, 20, /*paced=*/true, /*max_in_flight=*/1);
  rig.head.body = [](Packet& p) {
    if (p.frame.set_index == 3) throw std::runtime_error("injected head fault");
  };
  rig.render.body = [](Packet& p) {
    if (p.frame.set_index == 5) throw std::runtime_error("injected render fault");
  };
  std::atomic<int> hooked{0};
  const StageHook hook = [&](std::string_view stage, std::uint64_t set) {
    if (stage == "weights" && set == 7) throw std::runtime_error("injected hook fault");
    ++hooked;
  };
  rig.run(nullptr, hook);
  std::vector<std::uint64_t> expected;
  for (std::uint64_t i = 0; i < 20; ++i)
    if (i != 3 && i != 5 && i != 7) expected.push_back(i);
  EXPECT_EQ(rig.sink.seen(), expected);
  const auto weights = rig.weights.seen();
  EXPECT_EQ(std::count(weights.begin(), weights.end(), 3u), 0) << "a dropped set skips the later stages";
  const auto drops = rig.metrics.drops();
  EXPECT_EQ(drops.at("stage_error:head"), 1u);
  EXPECT_EQ(drops.at("stage_error:render"), 1u);
  EXPECT_EQ(drops.at("stage_error:weights"), 1u);
  EXPECT_EQ(rig.gate.in_flight(), 0u) << "every dropped set released its slot (max_in_flight 1: else the graph stalls)";
  EXPECT_EQ(rig.metrics.frames_done(), 17u);
  EXPECT_GT(hooked.load(), 0);
}

TEST(StreamGraph, StopEndsAnEndlessLiveSource) {
  Rig rig(2, 0, /*paced=*/false);
  rig.source.endless = true;
  std::atomic<bool> stop{false};
  rig.sink.body = [&](Packet&) {
    if (rig.sink.seen().size() >= 20) stop.store(true);
  };
  rig.run(&stop);  // returns: the source saw the stop and the sets in flight finished
  EXPECT_TRUE(rig.source.finished.load());
  EXPECT_GE(rig.sink.seen().size(), 20u);
  EXPECT_EQ(rig.gate.in_flight(), 0u);
  const auto seen = rig.sink.seen();
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));
}

TEST(StreamGraph, StopReleasesAPacedSourceWaitingAtTheGate) {
  // The tracker never finishes its first set until stop: a paced source
  // waiting for room must still end when the graph stops.
  Rig rig(1, 1000, /*paced=*/true, /*max_in_flight=*/1);
  std::atomic<bool> stop{false};
  rig.track.body = [&](Packet& p) {
    if (p.frame.set_index == 0) {
      stop.store(true);
      ASSERT_TRUE(wait_until([&] { return rig.source.finished.load(); }));
    }
  };
  rig.run(&stop);
  EXPECT_TRUE(rig.source.finished.load());
  EXPECT_LT(rig.graph->sets_in(), 1000u);
  EXPECT_EQ(rig.gate.in_flight(), 0u);
}

TEST(StreamGraph, ResamplingRunsBesideTheGraphWithoutHoldingItUp) {
  // The weights stage queues changes on every set. The first pass waits until
  // the sink has seen every set, and the sink waits at set 15 until that pass
  // runs: this ends only if the graph goes on while a pass runs. Passes never
  // overlap, and run on a thread of their own.
  Rig rig(1, 30, /*paced=*/true);
  rig.sink.body = [&](Packet& p) {
    if (p.frame.set_index == 15) {
      ASSERT_TRUE(wait_until([&] { return rig.resample.running.load() == 1; }));
    }
  };
  rig.weights.body = [&](Packet&) { rig.resample.pending.store(true); };
  std::set<std::thread::id> stage_threads;
  std::mutex m;
  rig.track.body = [&](Packet&) {
    std::lock_guard lock(m);
    stage_threads.insert(std::this_thread::get_id());
  };
  rig.resample.body = [&] {
    if (rig.resample.passes.load() == 0) {
      ASSERT_TRUE(wait_until([&] { return rig.sink.seen().size() == 30; }));
    }
  };
  rig.run(nullptr, {}, /*with_resample=*/true);
  EXPECT_EQ(rig.sink.seen(), iota(30));
  EXPECT_GE(rig.resample.passes.load(), 1);
  EXPECT_EQ(rig.resample.overlapped.load(), 0);
  EXPECT_EQ(stage_threads.count(rig.resample.pass_thread.load()), 0u);
  EXPECT_EQ(rig.metrics.stages().at("resample").count, static_cast<std::size_t>(rig.resample.passes.load()));
}

TEST(StreamGraph, EndToEndLatencyIsMeasuredOnThePipelineClock) {
  // One set in flight at a time; the render takes 7 ms of simulated time.
  Rig rig(2, 25, /*paced=*/true, /*max_in_flight=*/1);
  rig.render.body = [&](Packet& p) { rig.clock.set(p.arrival_ns + 7'000'000); };
  rig.run();
  const LatencySummary e2e = rig.metrics.end_to_end();
  EXPECT_EQ(e2e.count, 25u);
  EXPECT_NEAR(e2e.p50_ms, 7.0, 0.06);  // the histogram keeps 0.8 %
  EXPECT_NEAR(e2e.max_ms, 7.0, 0.06);
  EXPECT_EQ(rig.metrics.fps_over_time().size(), 1u) << "25 completions within the first simulated second";
}

TEST(InFlightGate, AdmitsUpToItsCapacityAndWakesWaitersOnLeaveAndClose) {
  InFlightGate gate(2);
  EXPECT_TRUE(gate.try_enter());
  EXPECT_TRUE(gate.try_enter());
  EXPECT_FALSE(gate.try_enter());
  EXPECT_TRUE(gate.full());
  std::atomic<int> woke{0};
  std::thread waiter([&] {
    if (gate.wait_for_room()) ++woke;
  });
  gate.leave();
  waiter.join();
  EXPECT_EQ(woke.load(), 1);
  gate.event_sent();  // an event not yet taken by the sync holds paced sources back
  EXPECT_TRUE(gate.try_enter());
  std::thread closed([&] { EXPECT_FALSE(gate.wait_for_room()); });
  gate.close();
  closed.join();
  EXPECT_THROW(InFlightGate(0), std::invalid_argument);
}

// The side-by-side video frame at a chosen height: the camera view scaled
// down to it with its landmarks where they were, the render beside it at
// its own size (nothing upscaled).
TEST(SideBySide, ScalesTheCameraViewAndItsLandmarksToTheVideoHeight) {
  const cv::Mat camera(480, 640, CV_8UC3, cv::Scalar(90, 90, 90));
  const cv::Mat render(240, 320, CV_8UC3, cv::Scalar(255, 255, 255));
  ViewLandmarks landmarks;
  landmarks.tracked = true;
  landmarks.points.x.assign(imm::kPointCount, 400.0f);  // every point on one spot
  landmarks.points.y.assign(imm::kPointCount, 300.0f);
  const cv::Mat small = compose_side_by_side(camera, landmarks, render, 240);
  ASSERT_EQ(small.rows, 240);
  ASSERT_EQ(small.cols, 640);
  const cv::Vec3b dot = small.at<cv::Vec3b>(150, 200);  // (400, 300) at half size
  EXPECT_GT(dot[1], 200) << "the landmarks are drawn where the camera saw them, scaled";
  EXPECT_EQ(small.at<cv::Vec3b>(10, 10), cv::Vec3b(90, 90, 90));
  EXPECT_EQ(small.at<cv::Vec3b>(120, 480), cv::Vec3b(255, 255, 255)) << "the render fills the right half";
  const cv::Mat full = compose_side_by_side(camera, landmarks, render);
  EXPECT_EQ(full.rows, 480);
  EXPECT_EQ(full.cols, 1280);
  EXPECT_GT(full.at<cv::Vec3b>(300, 400)[1], 200);
}

}  // namespace
}  // namespace facestream::stream
