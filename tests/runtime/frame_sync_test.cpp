// FrameSync: nearest match within half a frame period, drops counted, a
// stalled or ended camera does not stop the others.
#include "facestream/runtime/frame_sync.h"

#include <random>

#include <gtest/gtest.h>

namespace facestream {
namespace {

struct TestFrame {
  std::int64_t capture_ns;
  int id;
};

constexpr std::int64_t kPeriod = 33'333'333;  // 30 fps
using Sync = FrameSync<TestFrame>;

std::vector<Sync::Set> push_all(Sync& sync, std::size_t camera, std::int64_t t, int id) {
  return sync.push(camera, {t, id});
}

TEST(FrameSync, SingleCameraPassesEveryFrame) {
  Sync sync(1, kPeriod / 2, 3 * kPeriod);
  for (int i = 0; i < 10; ++i) {
    const auto sets = push_all(sync, 0, i * kPeriod, i);
    ASSERT_EQ(sets.size(), 1u);
    EXPECT_EQ(sets[0].frames[0]->id, i);
  }
  EXPECT_EQ(sync.stats().sets, 10u);
}

TEST(FrameSync, PairsTwoJitteredCamerasWithoutDrops) {
  // (1) Two cameras with ±5 ms jitter and a 7 ms offset pair frame for frame.
  Sync sync(2, kPeriod / 2, 3 * kPeriod);
  std::mt19937 rng(3);
  std::uniform_int_distribution<std::int64_t> jitter(-5'000'000, 5'000'000);
  std::vector<std::pair<int, int>> pairs;
  for (int i = 0; i < 100; ++i) {
    for (std::size_t cam = 0; cam < 2; ++cam) {
      const std::int64_t t = i * kPeriod + (cam == 1 ? 7'000'000 : 0) + jitter(rng) + 10 * kPeriod;
      for (auto& set : sync.push(cam, {t, i})) pairs.emplace_back(set.frames[0]->id, set.frames[1]->id);
    }
  }
  ASSERT_EQ(pairs.size(), 100u);
  for (const auto& [a, b] : pairs) EXPECT_EQ(a, b);
  EXPECT_EQ(sync.stats().unmatched, 0u);
}

TEST(FrameSync, DropsAndCountsAFrameWithNoPartner) {
  // (2) Camera 1 skips frame 3 (a device gap): camera 0's frame 3 is unmatched.
  Sync sync(2, kPeriod / 2, 3 * kPeriod);
  int sets = 0;
  for (int i = 0; i < 8; ++i) {
    sets += static_cast<int>(sync.push(0, {i * kPeriod, i}).size());
    if (i != 3) sets += static_cast<int>(sync.push(1, {i * kPeriod + 1'000'000, i}).size());
  }
  EXPECT_EQ(sync.stats().unmatched, 1u);
  EXPECT_EQ(sets, 7);
}

TEST(FrameSync, StalledCameraIsLeftOutAndRejoins) {
  // (3) Camera 1 stops after frame 4; after the stall time camera 0 carries on
  // alone; when camera 1 comes back with current frames it is paired again.
  Sync sync(2, kPeriod / 2, 3 * kPeriod);
  std::vector<Sync::Set> sets;
  auto take = [&](std::vector<Sync::Set> s) { for (auto& x : s) sets.push_back(std::move(x)); };
  for (int i = 0; i < 20; ++i) {
    take(sync.push(0, {i * kPeriod, i}));
    if (i <= 4 || i >= 12) take(sync.push(1, {i * kPeriod + 2'000'000, i}));
  }
  EXPECT_GE(sync.stats().stalls, 1u);
  int alone = 0, paired_after = 0;
  for (const auto& set : sets) {
    if (!set.frames[1]) ++alone;
    if (set.frames[1] && set.frames[1]->id >= 12) ++paired_after;
  }
  EXPECT_GE(alone, 4);              // frames 8..11 at least went out without camera 1
  EXPECT_EQ(paired_after, 7);       // frames 12..18 paired again (19 waits for camera 1's 19: it arrived)
  EXPECT_FALSE(sync.stalled(1));
}

TEST(FrameSync, AGapEveryCameraSharesStallsNoCamera) {
  // (4) A realtime replay skips frames 5..10 of both cameras (its latest-frame
  // policy). Camera 0's frame 11 comes first, six periods after camera 1's
  // last frame: camera 1 is not stalled but about to send its frame 11, and
  // the two pair again without a drop. Measured from camera 0's newest
  // frame, camera 1 was declared stalled, frame 11 went out alone and camera
  // 1's frame 11 was dropped unmatched (the 4-camera ring's sync_unmatched).
  Sync sync(2, kPeriod / 2, 3 * kPeriod);
  std::vector<Sync::Set> sets;
  auto take = [&](std::vector<Sync::Set> s) { for (auto& x : s) sets.push_back(std::move(x)); };
  for (int i = 0; i < 20; ++i) {
    if (i >= 5 && i <= 10) continue;
    take(sync.push(0, {i * kPeriod, i}));
    take(sync.push(1, {i * kPeriod + 1'000'000, i}));
  }
  EXPECT_EQ(sync.stats().unmatched, 0u);
  EXPECT_EQ(sync.stats().stalls, 0u);
  ASSERT_EQ(sets.size(), 14u);  // frames 0..4 and 11..19
  for (const auto& set : sets) {
    ASSERT_TRUE(set.frames[0] && set.frames[1]);
    EXPECT_EQ(set.frames[0]->id, set.frames[1]->id);
  }
}

TEST(FrameSync, EndedCameraIsNotWaitedFor) {
  Sync sync(2, kPeriod / 2, 100 * kPeriod);
  sync.push(0, {0, 0});
  sync.push(1, {0, 0});
  EXPECT_TRUE(sync.end_of_stream(1).empty());
  const auto sets = sync.push(0, {kPeriod, 1});
  ASSERT_EQ(sets.size(), 1u);
  EXPECT_FALSE(sets[0].frames[1]);
}

TEST(FrameSync, FlushEmitsWhatCanStillBePaired) {
  Sync sync(2, kPeriod / 2, 100 * kPeriod);
  sync.push(0, {0, 0});
  sync.push(0, {kPeriod, 1});
  EXPECT_EQ(sync.push(1, {1'000'000, 0}).size(), 1u);
  const auto rest = sync.flush();
  ASSERT_EQ(rest.size(), 1u);
  EXPECT_EQ(rest[0].frames[0]->id, 1);
}

TEST(FrameSync, RejectsOutOfOrderFramesAndUnknownCameras) {
  Sync sync(2, kPeriod / 2, 3 * kPeriod);
  sync.push(0, {kPeriod, 0});
  EXPECT_THROW(sync.push(0, {0, 1}), std::invalid_argument);
  EXPECT_THROW(sync.push(2, {0, 1}), std::invalid_argument);
  EXPECT_THROW(Sync(0, 1, 2), std::invalid_argument);
}

}  // namespace
}  // namespace facestream
