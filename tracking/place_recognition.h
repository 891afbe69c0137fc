#pragma once
// Place recognition over keyframes' ORB descriptors (issue 6, docs/tracking.md "Loop closure"):
// a binary vocabulary tree (hierarchical k-majority clustering of 256-bit descriptors under the
// Hamming distance, k-means++ seeding from a fixed seed), TF-IDF bag-of-words vectors compared
// with DBoW2's L1 score, and an inverted-file database of keyframes (Galvez-Lopez & Tardos,
// "Bags of Binary Words for Fast Place Recognition in Image Sequences", T-RO 2012, Eq. 1-3;
// Nister & Stewenius, CVPR 2006, for the tree). The code is the project's own; nothing is
// downloaded: `dualgrid vocabulary` trains a vocabulary from a dataset.

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "core/ids.h"

namespace dg::tracking {

struct VocabularyOptions {
  /// Children per node (k) and depth of the tree (L): at most k^L words.
  int branching = 10;
  int levels = 4;
  /// Assignment / majority-update rounds per node (stops earlier when no assignment changes).
  int max_iterations = 10;
  /// Seed of the k-means++ seeding: the same descriptors and seed give the same tree.
  std::uint64_t seed = 1;
  /// Training uses at most this many descriptors (an even subsample of all; 0 = all).
  int max_descriptors = 400000;

  void Check() const;
};

/// Sparse TF-IDF vector: (word, weight) sorted by word, L1-normalised (weights sum to 1).
struct BowVector {
  std::vector<std::pair<std::uint32_t, double>> entries;
  bool empty() const { return entries.empty(); }
};

/// DBoW2's L1 score of two L1-normalised vectors: s = 1 - |a - b|_1 / 2, in [0, 1]
/// (T-RO 2012 Eq. 2), computed over the words they share.
double BowScore(const BowVector& a, const BowVector& b);

/// A vocabulary tree. Immutable after Train / Load; Transform is const and thread-safe.
class Vocabulary {
 public:
  /// Trains from a set of descriptor matrices (CV_8UC1, 32 bytes per row), one per image: the
  /// tree from all rows, then the IDF weight of each word, log(images / images containing it).
  /// Throws InputError when there are fewer descriptors than `branching`.
  static Vocabulary Train(const std::vector<cv::Mat>& descriptors_per_image,
                          const VocabularyOptions& options);

  /// Binary file: magic "DGVOCAB", format version, k, L, node and word counts, the nodes
  /// (descriptor, first child, child count), the IDF weights, an FNV-1a checksum. Throws
  /// InputError(path) when it cannot be written.
  void Save(const std::string& path) const;
  /// Throws InputError naming `path` when the file is missing, truncated, of another version or
  /// corrupt (checksum, indices).
  static Vocabulary Load(const std::string& path);

  /// TF-IDF vector of an image's descriptors: tf = n_word / n, weight = tf * idf, L1-normalised.
  BowVector Transform(const cv::Mat& descriptors) const;
  /// Leaf word of one 32-byte descriptor (greedy descent, nearest child by Hamming distance).
  /// With `node`, also the tree node the descent passes at depth `node_level` (0 = the root; the
  /// leaf itself when it is shallower): DBoW2's direct index, which restricts descriptor
  /// matching to features under the same node.
  std::uint32_t WordOf(const unsigned char* descriptor, int node_level = 0,
                       std::uint32_t* node = nullptr) const;

  std::size_t words() const { return idf_.size(); }
  std::size_t nodes() const { return nodes_.size(); }
  int branching() const { return branching_; }
  int levels() const { return levels_; }
  double idf(std::uint32_t word) const { return idf_[word]; }

  static constexpr std::uint32_t kFormatVersion = 1;

 private:
  struct Node {
    std::array<std::uint64_t, 4> descriptor{};
    std::int32_t first_child = -1;  ///< children are contiguous; -1 for a leaf
    std::int32_t children = 0;
    std::int32_t word = -1;  ///< leaf: its word index
  };
  int branching_ = 0;
  int levels_ = 0;
  std::vector<Node> nodes_;  ///< breadth-first, root first
  std::vector<double> idf_;  ///< per word
};

struct PlaceMatch {
  KeyframeId keyframe;
  double score = 0.0;  ///< BowScore
};

/// Inverted-file database of keyframes' BoW vectors: for each word, the keyframes containing it
/// and their weights, so a query touches only keyframes that share a word with it.
class PlaceDatabase {
 public:
  /// Keeps the vectors (Find) of the newest `kept_vectors` keyframes only (0 = every one): Query
  /// needs only the inverted file, and the vectors are half of a long run's database.
  explicit PlaceDatabase(std::shared_ptr<const Vocabulary> vocabulary,
                         std::size_t kept_vectors = 0);

  /// Adds a keyframe (each id once).
  void Add(KeyframeId id, const BowVector& bow);
  /// The `max_results` keyframes with the highest score, best first, among those with id <=
  /// `newest` (newer keyframes are excluded); ties broken by the older id.
  std::vector<PlaceMatch> Query(
      const BowVector& bow, std::size_t max_results,
      KeyframeId newest = KeyframeId(std::numeric_limits<std::int64_t>::max())) const;
  /// The stored vector of `id` (its weights as stored: float precision), or nullopt when `id` is
  /// unknown or older than the kept vectors.
  std::optional<BowVector> Find(KeyframeId id) const;
  bool Contains(KeyframeId id) const { return index_.count(id) != 0; }

  std::size_t size() const { return ids_.size(); }
  const Vocabulary& vocabulary() const { return *vocabulary_; }
  /// Bytes the database holds (vectors, inverted file, index; element sizes times capacities,
  /// the vocabulary not included).
  std::size_t MemoryBytes() const;

 private:
  /// 8 bytes a word instead of BowVector's 16: a long run's database holds millions.
  struct Weight {
    std::uint32_t key = 0;  ///< a word (bows_) or an entry index into ids_ (inverted_)
    float weight = 0.0f;
  };
  std::shared_ptr<const Vocabulary> vocabulary_;
  std::size_t kept_vectors_ = 0;
  std::vector<KeyframeId> ids_;
  std::vector<std::vector<Weight>> bows_;  ///< per entry, by word; freed beyond kept_vectors_
  std::unordered_map<KeyframeId, std::uint32_t> index_;
  std::vector<std::vector<Weight>> inverted_;  ///< per word: the entries containing it
};

}  // namespace dg::tracking
