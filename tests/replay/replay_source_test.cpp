// Tests of ReplaySource: each mode driven by a SimulatedReplayClock, so the
// pacing assertions are exact and nothing depends on the machine's speed.
#include "facestream/replay/replay_source.h"

#include <chrono>
#include <limits>
#include <map>
#include <numeric>
#include <thread>

#include <gtest/gtest.h>

#include "sequence_fixtures.h"
#include "test_support.h"

namespace facestream {
namespace {

constexpr std::uint64_t kFrames = 12;

class ReplaySourceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test::temp_dir("seq");
    test::write_synthetic_sequence(dir_, test::two_camera_description(), kFrames);
    reader_.emplace(dir_);
  }
  std::filesystem::path dir_;
  std::optional<SequenceReader> reader_;
};

// (1) every frame of every camera arrives exactly once; (2) per camera in
// frame order; (3) over all cameras in capture-time order; (4) seq counts
// deliveries; (5) the pixels are the recorded ones; (6) fast never waits.
TEST_F(ReplaySourceTest, FastDeliversEveryFrameOnceInOrder) {
  SimulatedReplayClock clock(5'000);
  ReplaySource replay(*reader_, clock, {.mode = ReplayMode::kFast});
  std::map<std::size_t, std::uint64_t> next_index;
  std::int64_t last_capture = std::numeric_limits<std::int64_t>::min();
  std::uint64_t seq = 0;
  while (const auto frame = replay.next()) {
    EXPECT_EQ(frame->seq, seq++);
    EXPECT_EQ(frame->frame_index, next_index[frame->camera]++) << "camera " << frame->camera;
    EXPECT_GE(frame->capture_time_ns, last_capture);
    last_capture = frame->capture_time_ns;
    EXPECT_EQ(frame->capture_time_ns, test::synthetic_capture_ns(frame->camera, frame->frame_index, 30.0));
    EXPECT_EQ(frame->device_sequence, 100 + frame->frame_index);
    EXPECT_EQ(frame->camera_id, frame->camera == 0 ? "left" : "right");
    const int type = frame->camera == 0 ? CV_8UC3 : CV_8UC1;
    EXPECT_TRUE(test::identical(frame->image, test::synthetic_frame(frame->camera, frame->frame_index, 96, 64, type)));
  }
  EXPECT_EQ(next_index[0], kFrames);
  EXPECT_EQ(next_index[1], kFrames);
  EXPECT_EQ(replay.stats().delivered, 2 * kFrames);
  EXPECT_EQ(clock.waits(), 0u);
  EXPECT_FALSE(replay.next());  // stays at the end
}

// Decoding on the calling thread (no workers) yields the same stream.
TEST_F(ReplaySourceTest, FastWithoutPrefetchDeliversTheSameFrames) {
  SimulatedReplayClock clock;
  ReplaySource replay(*reader_, clock, {.mode = ReplayMode::kFast, .loop = ReplayLoop::kLoop, .frame_limit = 20,
                                        .prefetch_frames = 0});
  std::map<std::size_t, std::uint64_t> delivered;
  while (const auto frame = replay.next()) {
    const std::uint64_t n = delivered[frame->camera]++;
    EXPECT_EQ(frame->frame_index, n % kFrames);
    const int type = frame->camera == 0 ? CV_8UC3 : CV_8UC1;
    EXPECT_TRUE(test::identical(frame->image, test::synthetic_frame(frame->camera, frame->frame_index, 96, 64, type)));
  }
  EXPECT_EQ(delivered[0], 20u);
  EXPECT_EQ(delivered[1], 20u);
}

// A source destroyed mid-stream stops its decode workers (no hang, no leak).
TEST_F(ReplaySourceTest, DestroyedMidStream) {
  SimulatedReplayClock clock;
  for (int i = 0; i < 3; ++i) {
    ReplaySource replay(*reader_, clock, {.mode = ReplayMode::kFast, .loop = ReplayLoop::kLoop, .frame_limit = 1000});
    ASSERT_TRUE(replay.next());
  }
}

// Realtime: each frame is released exactly when its recorded capture time,
// relative to the first frame, has elapsed on the clock, including the
// recording's jitter; a consumer that keeps up sees no late frames.
TEST_F(ReplaySourceTest, RealtimeFollowsRecordedTimestamps) {
  constexpr std::int64_t kStart = 77'000'000;
  SimulatedReplayClock clock(kStart);
  ReplaySource replay(*reader_, clock, {.mode = ReplayMode::kRealtime});
  const std::int64_t first = test::synthetic_capture_ns(0, 0, 30.0);
  std::uint64_t count = 0;
  while (const auto frame = replay.next()) {
    EXPECT_EQ(frame->delivered_ns - kStart, frame->capture_time_ns - first) << "frame seq " << frame->seq;
    clock.advance_ns(2'000'000);  // the consumer takes 2 ms per frame: well within a frame period
    ++count;
  }
  EXPECT_EQ(count, 2 * kFrames);
  EXPECT_EQ(replay.stats().late, 0u);
}

// A consumer slower than the recording still gets every frame, later and
// later; each late frame is counted (a live camera would drop them, which
// is the graph's flow limiter's job, not the source's).
TEST_F(ReplaySourceTest, RealtimeSlowConsumerGetsEveryFrameLate) {
  SimulatedReplayClock clock;
  ReplaySource replay(*reader_, clock, {.mode = ReplayMode::kRealtime});
  std::uint64_t count = 0;
  while (replay.next()) {
    clock.advance_ns(50'000'000);  // 50 ms per frame, two cameras at 30 fps: far too slow
    ++count;
  }
  EXPECT_EQ(count, 2 * kFrames);
  EXPECT_GT(replay.stats().late, kFrames);
  EXPECT_GT(replay.stats().max_lateness_ns, 500'000'000);
}

// skip_late_ns: the same slow consumer loses frames instead of drifting;
// what it gets is never much later than the deadline, undecoded frames
// included.
TEST_F(ReplaySourceTest, RealtimeSlowConsumerWithSkipLateDropsFramesAndStaysCurrent) {
  {
    // A simulated clock is not thread-safe: decode on the calling thread.
    SimulatedReplayClock clock;
    std::vector<std::uint64_t> reported(reader_->camera_count(), 0);
    const ReplaySource::Config config{.mode = ReplayMode::kRealtime,
                                      .prefetch_frames = 0,
                                      .skip_late_ns = 40'000'000,
                                      .on_skipped = [&](std::size_t camera) { ++reported.at(camera); }};
    ReplaySource replay(*reader_, clock, config);
    std::uint64_t count = 0;
    std::int64_t worst = 0;
    const std::int64_t start = clock.now_ns();
    while (const auto f = replay.next()) {
      worst = std::max(worst, f->delivered_ns - (start + f->capture_time_ns - reader_->timestamps(0).front().capture_time_ns));
      clock.advance_ns(50'000'000);
      ++count;
    }
    EXPECT_LT(count, 2 * kFrames);
    EXPECT_EQ(count + replay.stats().skipped_late, 2 * kFrames) << "every frame is delivered or skipped";
    EXPECT_EQ(replay.stats().delivered, count);
    EXPECT_LE(worst, 40'000'000 + 1) << "a delivered frame is at most skip_late_ns late";
    EXPECT_EQ(std::accumulate(reported.begin(), reported.end(), std::uint64_t{0}), replay.stats().skipped_late)
        << "on_skipped reports every skipped frame";
  }
  // With a steady clock and decode workers: a consumer slower than the
  // recording keeps up by skipping.
  SteadyReplayClock steady;
  ReplaySource replay(*reader_, steady, {.mode = ReplayMode::kRealtime, .prefetch_frames = 2, .skip_late_ns = 20'000'000});
  std::uint64_t count = 0;
  while (replay.next()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(45));
    ++count;
  }
  EXPECT_GT(replay.stats().skipped_late, 0u);
  EXPECT_EQ(count + replay.stats().skipped_late, 2 * kFrames);
}

// consumer_busy is judged at a frame's due time. Decode workers prefetch two
// frames ahead, so asking when a worker reaches a frame would judge it by a
// backlog that clears before it is due: the avatar's first streaming second
// lost 2-4 frames so behind its first (55 ms) acquisition.
TEST_F(ReplaySourceTest, RealtimeConsumerBusyJudgesAFrameAtItsDueTime) {
  SteadyReplayClock steady;
  std::int64_t busy_until = std::numeric_limits<std::int64_t>::max();
  const ReplaySource::Config config{.mode = ReplayMode::kRealtime,
                                    .prefetch_frames = 2,
                                    .consumer_busy = [&] { return steady.now_ns() < busy_until; }};
  ReplaySource replay(*reader_, steady, config);
  const std::int64_t first_capture = reader_->timestamps(0).front().capture_time_ns;
  constexpr std::int64_t kBusyNs = 83'000'000;  // the frames due at 0, 33 and 67 ms find the consumer busy
  busy_until = steady.now_ns() + kBusyNs;
  std::map<std::int64_t, int> delivered_at_offset;
  while (const auto f = replay.next())
    if (!f->image.empty()) ++delivered_at_offset[f->capture_time_ns - first_capture];
  EXPECT_EQ(delivered_at_offset.count(0), 0u) << "the first instant finds the consumer busy";
  std::uint64_t after = 0;
  for (const auto& [offset, n] : delivered_at_offset)
    if (offset >= kBusyNs) after += static_cast<std::uint64_t>(n);
  std::uint64_t due_after = 0;
  for (std::size_t c = 0; c < reader_->camera_count(); ++c)
    for (const FrameTimestamp& t : reader_->timestamps(c)) due_after += t.capture_time_ns - first_capture >= kBusyNs;
  EXPECT_EQ(after, due_after) << "every frame due after the backlog cleared is delivered, prefetched ones included";
}

// Loop: frame indices restart each pass while capture times keep growing
// (shifted by the recording's length plus one period); the frame limit
// counts across passes.
// A decoded frame is delivered even when it ends up later than
// skip_late_ns: skipping is decided before decoding only. With a deadline
// no decode can meet (1 ns), discarding late decoded frames would deliver
// nothing at all — the soak of issue 9 saw minutes without a frame on a
// loaded machine. Decode workers prefetch, so frames are ready at their due
// time and only the wake-up jitter makes them late.
TEST_F(ReplaySourceTest, RealtimeDecodedFramesAreDeliveredEvenWhenLaterThanSkipLate) {
  SteadyReplayClock steady;
  ReplaySource replay(*reader_, steady, {.mode = ReplayMode::kRealtime, .prefetch_frames = 2, .skip_late_ns = 1});
  std::uint64_t count = 0;
  while (replay.next()) ++count;
  EXPECT_GT(count, 0u) << "decoded frames must not be thrown away";
  EXPECT_EQ(count + replay.stats().skipped_late, 2 * kFrames);
  EXPECT_EQ(replay.stats().delivered, count);
}

TEST_F(ReplaySourceTest, LoopWithFrameLimit) {
  SimulatedReplayClock clock;
  ReplaySource replay(*reader_, clock, {.mode = ReplayMode::kFast, .loop = ReplayLoop::kLoop, .frame_limit = 30});
  std::map<std::size_t, std::uint64_t> delivered;
  std::map<std::size_t, std::int64_t> last_capture;
  while (const auto frame = replay.next()) {
    const std::uint64_t n = delivered[frame->camera]++;
    EXPECT_EQ(frame->frame_index, n % kFrames);
    EXPECT_EQ(frame->loop_pass, n / kFrames);
    if (n > 0) {
      EXPECT_GT(frame->capture_time_ns, last_capture[frame->camera]);
    }
    last_capture[frame->camera] = frame->capture_time_ns;
  }
  EXPECT_EQ(delivered[0], 30u);
  EXPECT_EQ(delivered[1], 30u);
  EXPECT_EQ(replay.stats().loop_passes, 2u);
}

// Capture times may span [0, 2^62]; a loop over such a sequence ends once
// the shifted times would pass 2^62 + 2^61, instead of overflowing int64
// (undefined behaviour, and a due time in the past for realtime replay).
TEST(ReplaySource, LoopOverTheWholeTimeRangeEndsInsteadOfOverflowing) {
  const auto dir = test::temp_dir("seq_range");
  {
    SequenceWriter writer(dir, test::two_camera_description());
    writer.write_frame(0, cv::Mat(64, 96, CV_8UC3, cv::Scalar::all(9)), 0, 0);
    writer.write_frame(1, cv::Mat(64, 96, CV_8UC1, cv::Scalar::all(9)), 1, 0);
    writer.write_frame(0, cv::Mat(64, 96, CV_8UC3, cv::Scalar::all(9)), kMaxCaptureTimeNs, 1);
    writer.write_frame(1, cv::Mat(64, 96, CV_8UC1, cv::Scalar::all(9)), kMaxCaptureTimeNs, 1);
    writer.close();
  }
  const SequenceReader reader(dir);
  SimulatedReplayClock clock;
  ReplaySource replay(reader, clock, {.mode = ReplayMode::kFast, .loop = ReplayLoop::kLoop, .frame_limit = 50});
  std::uint64_t delivered = 0;
  while (replay.next()) ++delivered;
  EXPECT_EQ(delivered, 4u);  // one pass; the second would shift 2^62 by 2^62
  EXPECT_EQ(replay.stats().loop_passes, 0u);
}

TEST_F(ReplaySourceTest, FrameLimitWithoutLoop) {
  SimulatedReplayClock clock;
  ReplaySource replay(*reader_, clock, {.mode = ReplayMode::kFast, .frame_limit = 5});
  std::map<std::size_t, std::uint64_t> delivered;
  while (const auto frame = replay.next()) {
    EXPECT_LT(frame->frame_index, 5u);
    ++delivered[frame->camera];
  }
  EXPECT_EQ(delivered[0], 5u);
  EXPECT_EQ(delivered[1], 5u);
}

// A limit larger than the recording without loop simply ends at the end.
TEST_F(ReplaySourceTest, FrameLimitBeyondTheEndStopsAtTheEnd) {
  SimulatedReplayClock clock;
  ReplaySource replay(*reader_, clock, {.mode = ReplayMode::kFast, .frame_limit = 1000});
  std::uint64_t count = 0;
  while (replay.next()) ++count;
  EXPECT_EQ(count, 2 * kFrames);
}

TEST(SimulatedReplayClock, OnlyMovesWhenTold) {
  SimulatedReplayClock clock(10);
  clock.sleep_until_ns(5);  // in the past: no wait
  EXPECT_EQ(clock.now_ns(), 10);
  EXPECT_EQ(clock.waits(), 0u);
  clock.sleep_until_ns(25);
  EXPECT_EQ(clock.now_ns(), 25);
  EXPECT_EQ(clock.waits(), 1u);
  clock.advance_ns(5);
  EXPECT_EQ(clock.now_ns(), 30);
  EXPECT_THROW(clock.advance_ns(-1), std::invalid_argument);
}

}  // namespace
}  // namespace facestream
