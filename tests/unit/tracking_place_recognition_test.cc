// The bag-of-binary-words vocabulary and database (tracking/place_recognition.h): deterministic
// training, Save / Load round trip, corrupt files are InputErrors naming the file, and views of a
// synthetic street are recognised among the stored keyframes (top-1 against ground truth).

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <iterator>
#include <optional>
#include <random>
#include <vector>

#include "tests/support/test_support.h"
#include "tests/unit/tracking_loop_test_util.h"
#include "tracking/place_recognition.h"

namespace dg::tracking {
namespace {

// `images` descriptor sets of `rows` rows each: noisy copies of 60 prototypes (clusters exist).
std::vector<cv::Mat> RandomDescriptors(int images, int rows, unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<cv::Mat> protos;
  for (int p = 0; p < 60; ++p) {
    cv::Mat d(1, 32, CV_8UC1);
    for (int b = 0; b < 32; ++b) d.at<unsigned char>(0, b) = static_cast<unsigned char>(rng());
    protos.push_back(d);
  }
  std::vector<cv::Mat> out;
  for (int i = 0; i < images; ++i) {
    cv::Mat m(rows, 32, CV_8UC1);
    for (int r = 0; r < rows; ++r) {
      protos[rng() % protos.size()].copyTo(m.row(r));
      for (int flip = 0; flip < 12; ++flip) m.at<unsigned char>(r, rng() % 32) ^= 1u << (rng() % 8);
    }
    out.push_back(m);
  }
  return out;
}

std::string ReadBytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

VocabularyOptions SmallOptions() {
  VocabularyOptions o;
  o.branching = 5;
  o.levels = 3;
  return o;
}

TEST(Vocabulary, TrainingIsDeterministicAndFillsTheTree) {
  const std::vector<cv::Mat> data = RandomDescriptors(20, 400, 3);
  const Vocabulary a = Vocabulary::Train(data, SmallOptions());
  const Vocabulary b = Vocabulary::Train(data, SmallOptions());
  EXPECT_LE(a.words(), 125u);
  // At least one word per prototype: clusters of noisy copies of one prototype converge to the
  // same majority centre, so not every one of the 5^3 leaves survives.
  EXPECT_GE(a.words(), 60u);
  dg::test::TempDir dir;
  a.Save(dir / "a.bin");
  b.Save(dir / "b.bin");
  EXPECT_EQ(ReadBytes(dir / "a.bin"), ReadBytes(dir / "b.bin"));
  // An image's own BoW vector is L1-normalised and scores 1 with itself.
  const BowVector v = a.Transform(data[0]);
  double sum = 0.0;
  for (const auto& e : v.entries) sum += e.second;
  EXPECT_NEAR(sum, 1.0, 1e-12);
  EXPECT_NEAR(BowScore(v, v), 1.0, 1e-12);
  EXPECT_DOUBLE_EQ(BowScore(v, BowVector()), 0.0);
  // A noisy copy of the same image scores higher than another image.
  cv::Mat noisy = data[0].clone();
  std::mt19937 rng(9);
  for (int r = 0; r < noisy.rows; ++r) noisy.at<unsigned char>(r, rng() % 32) ^= 1;
  EXPECT_GT(BowScore(v, a.Transform(noisy)), BowScore(v, a.Transform(data[1])) + 0.2);
}

TEST(Vocabulary, SaveLoadRoundTrip) {
  const std::vector<cv::Mat> data = RandomDescriptors(10, 300, 5);
  const Vocabulary a = Vocabulary::Train(data, SmallOptions());
  dg::test::TempDir dir;
  a.Save(dir / "voc.bin");
  const Vocabulary b = Vocabulary::Load(dir / "voc.bin");
  EXPECT_EQ(b.words(), a.words());
  EXPECT_EQ(b.nodes(), a.nodes());
  EXPECT_EQ(b.branching(), 5);
  EXPECT_EQ(b.levels(), 3);
  for (const cv::Mat& m : data) {
    const BowVector va = a.Transform(m), vb = b.Transform(m);
    ASSERT_EQ(va.entries.size(), vb.entries.size());
    for (std::size_t i = 0; i < va.entries.size(); ++i) {
      EXPECT_EQ(va.entries[i].first, vb.entries[i].first);
      EXPECT_EQ(va.entries[i].second, vb.entries[i].second);
    }
  }
  b.Save(dir / "again.bin");
  EXPECT_EQ(ReadBytes(dir / "voc.bin"), ReadBytes(dir / "again.bin"));
}

TEST(Vocabulary, CorruptFilesAreInputErrorsNamingTheFile) {
  const Vocabulary a = Vocabulary::Train(RandomDescriptors(5, 200, 7), SmallOptions());
  dg::test::TempDir dir;
  const std::string good_path = dir / "voc.bin";
  a.Save(good_path);
  const std::string good = ReadBytes(good_path);

  auto message_for = [&](const std::string& name, const std::string& bytes) {
    const std::string path = dir / name;
    WriteBytes(path, bytes);
    const std::string m = dg::test::InputErrorMessage([&] { Vocabulary::Load(path); });
    EXPECT_NE(m.find(path), std::string::npos) << m;
    return m;
  };
  std::string flipped = good;
  flipped[good.size() / 2] ^= 0x10;
  EXPECT_NE(message_for("flipped.bin", flipped).find("checksum"), std::string::npos);
  EXPECT_NE(message_for("short.bin", good.substr(0, good.size() - 100)).find("truncated"),
            std::string::npos);
  EXPECT_NE(message_for("tiny.bin", good.substr(0, 10)).find("header"), std::string::npos);
  std::string magic = good;
  magic[0] = 'X';
  EXPECT_NE(message_for("magic.bin", magic).find("magic"), std::string::npos);
  std::string version = good;
  version[8] = 9;  // the version field follows the 8-byte magic
  EXPECT_NE(message_for("version.bin", version).find("version 9"), std::string::npos);
  const std::string missing = dir / "missing.bin";
  EXPECT_NE(dg::test::InputErrorMessage([&] { Vocabulary::Load(missing); }).find(missing),
            std::string::npos);
  EXPECT_NO_THROW(Vocabulary::Load(good_path));
}

TEST(Vocabulary, OptionsCheckNamesTheKey) {
  VocabularyOptions o;
  o.branching = 1;
  EXPECT_NE(dg::test::InputErrorMessage([&] { o.Check(); }).find("vocabulary.branching"),
            std::string::npos);
  o = VocabularyOptions();
  o.levels = 0;
  EXPECT_NE(dg::test::InputErrorMessage([&] { o.Check(); }).find("vocabulary.levels"),
            std::string::npos);
  EXPECT_NE(dg::test::InputErrorMessage([] {
              Vocabulary::Train({cv::Mat(3, 32, CV_8UC1, cv::Scalar(1))}, VocabularyOptions());
            }).find("too few descriptors"),
            std::string::npos);
}

// Views of a synthetic street, stored every 8 m; queries 1 m further, 0.4 m to the side and
// turned by 3 degrees must find the stored view of their place first. The vocabulary is the
// committed default (configs/vocabulary/orb_street.bin), trained on another street (seed 7).
TEST(PlaceDatabase, RecognisesStreetViewsAgainstGroundTruth) {
  const Trajectory path =
      synth::MakeTrajectory(synth::SceneKind::kStreet, synth::TrajectoryKind::kWalk, 260, 10.0);
  const looptest::SyntheticStreet street(path, 1);
  auto vocabulary =
      std::make_shared<const Vocabulary>(Vocabulary::Load(looptest::DefaultVocabularyPath()));
  PlaceDatabase db(vocabulary);
  constexpr int kPlaces = 10;
  for (int p = 0; p < kPlaces; ++p) {
    db.Add(KeyframeId(p),
           vocabulary->Transform(street.Keyframe(path[8 * p].T_w_c, 1000 + p, false).descriptors));
  }
  ASSERT_EQ(db.size(), static_cast<std::size_t>(kPlaces));
  int top1 = 0;
  double margin_sum = 0.0;
  for (int p = 0; p < kPlaces; ++p) {
    Pose T = path[8 * p + 1].T_w_c;
    T.translation() += T.linear() * Eigen::Vector3d(0.4, 0.0, 0.0);
    T.linear() = T.linear() *
                 Eigen::AngleAxisd(3.0 * M_PI / 180.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
    const BowVector q = vocabulary->Transform(street.Keyframe(T, 2000 + p, false).descriptors);
    const std::vector<PlaceMatch> r = db.Query(q, 3);
    ASSERT_FALSE(r.empty());
    top1 += r[0].keyframe == KeyframeId(p);
    if (r.size() > 1) margin_sum += r[0].score / r[1].score;
    // Keyframes newer than `newest` are excluded.
    for (const PlaceMatch& m : db.Query(q, 10, KeyframeId(3))) EXPECT_LE(m.keyframe.value(), 3);
  }
  RecordProperty("top1", top1);
  RecordProperty("mean_best_to_second_ratio", std::to_string(margin_sum / kPlaces));
  std::printf("place recognition: top-1 %d / %d, best / second score %.2f\n", top1, kPlaces,
              margin_sum / kPlaces);
  EXPECT_GE(top1, 9);
}

// A database keeping the vectors of its newest 2 keyframes only answers every query as one keeping
// all of them (Query reads the inverted file alone), finds the newest 2, not the older ones, and
// holds less.
TEST(PlaceDatabase, KeepingOnlyTheNewestVectorsChangesNoQuery) {
  const Trajectory path =
      synth::MakeTrajectory(synth::SceneKind::kStreet, synth::TrajectoryKind::kWalk, 60, 10.0);
  const looptest::SyntheticStreet street(path, 1);
  auto vocabulary =
      std::make_shared<const Vocabulary>(Vocabulary::Load(looptest::DefaultVocabularyPath()));
  PlaceDatabase all(vocabulary), newest(vocabulary, 2);
  constexpr int kPlaces = 6;
  std::vector<BowVector> bows;
  for (int p = 0; p < kPlaces; ++p) {
    bows.push_back(
        vocabulary->Transform(street.Keyframe(path[8 * p].T_w_c, 1000 + p, false).descriptors));
    all.Add(KeyframeId(p), bows.back());
    newest.Add(KeyframeId(p), bows.back());
  }
  for (int p = 0; p < kPlaces; ++p) {
    const std::vector<PlaceMatch> a = all.Query(bows[p], kPlaces),
                                  b = newest.Query(bows[p], kPlaces);
    ASSERT_EQ(a.size(), b.size());
    for (std::size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].keyframe, b[i].keyframe);
      EXPECT_EQ(a[i].score, b[i].score);
    }
    EXPECT_EQ(a[0].keyframe, KeyframeId(p));
    const std::optional<BowVector> found = newest.Find(KeyframeId(p));
    if (p < kPlaces - 2) {
      EXPECT_FALSE(found) << p;
    } else {
      ASSERT_TRUE(found) << p;
      EXPECT_EQ(found->entries, all.Find(KeyframeId(p))->entries);
    }
  }
  EXPECT_LT(newest.MemoryBytes(), all.MemoryBytes());
}

}  // namespace
}  // namespace dg::tracking
