#include "tracking/place_recognition.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <deque>
#include <fstream>
#include <iterator>
#include <random>
#include <sstream>

#include "core/error.h"

namespace dg::tracking {

namespace {

using Desc = std::array<std::uint64_t, 4>;

Desc ToDesc(const unsigned char* p) {
  Desc d;
  std::memcpy(d.data(), p, 32);
  return d;
}

int Hamming(const Desc& a, const Desc& b) {
  return __builtin_popcountll(a[0] ^ b[0]) + __builtin_popcountll(a[1] ^ b[1]) +
         __builtin_popcountll(a[2] ^ b[2]) + __builtin_popcountll(a[3] ^ b[3]);
}

// Uniform double in [0, 1) from the generator (not std::uniform_real_distribution, whose output
// is implementation-defined: the tree must be the same on every standard library).
double Uniform01(std::mt19937_64* rng) { return static_cast<double>((*rng)() >> 11) * 0x1.0p-53; }

// Bitwise majority of the members (k-medians under the Hamming distance); ties give 0.
Desc Majority(const std::vector<Desc>& all, const std::vector<std::uint32_t>& members) {
  std::array<std::uint32_t, 256> count{};
  for (std::uint32_t m : members) {
    const Desc& d = all[m];
    for (int w = 0; w < 4; ++w) {
      std::uint64_t x = d[static_cast<std::size_t>(w)];
      while (x != 0) {
        const int b = __builtin_ctzll(x);
        ++count[static_cast<std::size_t>(64 * w + b)];
        x &= x - 1;
      }
    }
  }
  Desc out{};
  const std::size_t n = members.size();
  for (std::size_t b = 0; b < 256; ++b)
    if (2 * count[b] > n) out[b / 64] |= std::uint64_t{1} << (b % 64);
  return out;
}

// k-majority clustering of `members` (k-means++ seeding, then assignment / majority rounds).
// Returns the non-empty clusters' centres and members.
void Cluster(const std::vector<Desc>& all, const std::vector<std::uint32_t>& members, int k,
             int max_iterations, std::mt19937_64* rng, std::vector<Desc>* centres,
             std::vector<std::vector<std::uint32_t>>* groups) {
  centres->clear();
  groups->clear();
  const std::size_t n = members.size();
  if (n <= static_cast<std::size_t>(k)) {
    for (std::uint32_t m : members) {
      centres->push_back(all[m]);
      groups->push_back({m});
    }
    return;
  }
  // k-means++ seeding (Arthur & Vassilvitskii 2007) with the squared Hamming distance.
  std::vector<double> d2(n, std::numeric_limits<double>::infinity());
  centres->push_back(all[members[static_cast<std::size_t>((*rng)() % n)]]);
  while (static_cast<int>(centres->size()) < k) {
    double sum = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      const double d = Hamming(all[members[i]], centres->back());
      d2[i] = std::min(d2[i], d * d);
      sum += d2[i];
    }
    if (sum <= 0.0) break;  // every member equals a centre
    double r = Uniform01(rng) * sum;
    std::size_t pick = n - 1;
    for (std::size_t i = 0; i < n; ++i) {
      r -= d2[i];
      if (r < 0.0) {
        pick = i;
        break;
      }
    }
    centres->push_back(all[members[pick]]);
  }
  const std::size_t kc = centres->size();
  std::vector<std::uint32_t> assignment(n, 0);
  for (int it = 0; it < max_iterations; ++it) {
    bool changed = it == 0;
    for (std::size_t i = 0; i < n; ++i) {
      const Desc& d = all[members[i]];
      int best = std::numeric_limits<int>::max();
      std::uint32_t best_c = 0;
      for (std::size_t c = 0; c < kc; ++c) {
        const int h = Hamming(d, (*centres)[c]);
        if (h < best) {
          best = h;
          best_c = static_cast<std::uint32_t>(c);
        }
      }
      if (assignment[i] != best_c) changed = true;
      assignment[i] = best_c;
    }
    if (!changed) break;
    std::vector<std::vector<std::uint32_t>> g(kc);
    for (std::size_t i = 0; i < n; ++i) g[assignment[i]].push_back(members[i]);
    for (std::size_t c = 0; c < kc; ++c)
      if (!g[c].empty()) (*centres)[c] = Majority(all, g[c]);
  }
  std::vector<std::vector<std::uint32_t>> g(kc);
  for (std::size_t i = 0; i < n; ++i) g[assignment[i]].push_back(members[i]);
  std::vector<Desc> kept;
  for (std::size_t c = 0; c < kc; ++c) {
    if (g[c].empty()) continue;
    kept.push_back((*centres)[c]);
    groups->push_back(std::move(g[c]));
  }
  *centres = std::move(kept);
}

// FNV-1a, 64 bit.
std::uint64_t Fnv1a(const char* data, std::size_t n) {
  std::uint64_t h = 1469598103934665603ull;
  for (std::size_t i = 0; i < n; ++i) {
    h ^= static_cast<unsigned char>(data[i]);
    h *= 1099511628211ull;
  }
  return h;
}

constexpr char kMagic[8] = {'D', 'G', 'V', 'O', 'C', 'A', 'B', '\0'};
constexpr std::size_t kHeaderBytes = 8 + 5 * 4;
constexpr std::size_t kNodeBytes = 32 + 4 + 4;

template <typename T>
void Put(std::string* out, T value) {
  char b[sizeof(T)];
  std::memcpy(b, &value, sizeof(T));
  out->append(b, sizeof(T));
}

template <typename T>
T Get(const std::string& in, std::size_t* pos) {
  T value;
  std::memcpy(&value, in.data() + *pos, sizeof(T));
  *pos += sizeof(T);
  return value;
}

}  // namespace

void VocabularyOptions::Check() const {
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (branching < 2 || branching > 64) fail("vocabulary.branching", "must be in 2..64");
  if (levels < 1 || levels > 8) fail("vocabulary.levels", "must be in 1..8");
  if (std::pow(static_cast<double>(branching), levels) > 2e7)
    fail("vocabulary.levels", "branching^levels must be <= 2e7 words");
  if (max_iterations < 1) fail("vocabulary.max_iterations", "must be >= 1");
  if (max_descriptors < 0) fail("vocabulary.max_descriptors", "must be >= 0 (0 = all)");
}

double BowScore(const BowVector& a, const BowVector& b) {
  // For positive weights |x| + |y| - |x - y| = 2 min(x, y): s = sum over shared words of min.
  double s = 0.0;
  auto i = a.entries.begin(), j = b.entries.begin();
  while (i != a.entries.end() && j != b.entries.end()) {
    if (i->first < j->first) {
      ++i;
    } else if (j->first < i->first) {
      ++j;
    } else {
      s += std::min(i->second, j->second);
      ++i;
      ++j;
    }
  }
  return s;
}

Vocabulary Vocabulary::Train(const std::vector<cv::Mat>& images, const VocabularyOptions& options) {
  options.Check();
  std::size_t total = 0;
  for (const cv::Mat& m : images) {
    if (m.empty()) continue;
    if (m.type() != CV_8UC1 || m.cols != 32)
      throw InputError(ErrorContext{"", 0, "descriptors"}, "expected CV_8UC1 rows of 32 bytes");
    total += static_cast<std::size_t>(m.rows);
  }
  if (total < static_cast<std::size_t>(options.branching))
    throw InputError(ErrorContext{"", 0, "descriptors"},
                     "too few descriptors to train a vocabulary (" + std::to_string(total) + ")");
  // An even subsample when there are more than max_descriptors.
  const std::size_t keep = options.max_descriptors > 0
                               ? std::min(total, static_cast<std::size_t>(options.max_descriptors))
                               : total;
  std::vector<Desc> all;
  all.reserve(keep);
  std::size_t seen = 0;
  for (const cv::Mat& m : images) {
    for (int r = 0; r < m.rows; ++r, ++seen) {
      // Row `seen` is kept when floor(seen * keep / total) advances.
      if ((seen + 1) * keep / total != seen * keep / total) all.push_back(ToDesc(m.ptr(r)));
    }
  }

  Vocabulary v;
  v.branching_ = options.branching;
  v.levels_ = options.levels;
  std::mt19937_64 rng(options.seed);
  struct Pending {
    std::int32_t node;
    int level;
    std::vector<std::uint32_t> members;
  };
  std::deque<Pending> queue;
  v.nodes_.push_back(Node{});
  {
    std::vector<std::uint32_t> members(all.size());
    for (std::size_t i = 0; i < all.size(); ++i) members[i] = static_cast<std::uint32_t>(i);
    queue.push_back({0, 0, std::move(members)});
  }
  std::vector<Desc> centres;
  std::vector<std::vector<std::uint32_t>> groups;
  while (!queue.empty()) {
    Pending p = std::move(queue.front());
    queue.pop_front();
    if (p.level >= options.levels || p.members.size() <= 1) continue;  // a leaf
    Cluster(all, p.members, options.branching, options.max_iterations, &rng, &centres, &groups);
    if (centres.size() <= 1 && p.level > 0) continue;  // identical descriptors: stays a leaf
    const auto first = static_cast<std::int32_t>(v.nodes_.size());
    v.nodes_[static_cast<std::size_t>(p.node)].first_child = first;
    v.nodes_[static_cast<std::size_t>(p.node)].children = static_cast<std::int32_t>(centres.size());
    for (std::size_t c = 0; c < centres.size(); ++c) {
      Node n;
      n.descriptor = centres[c];
      v.nodes_.push_back(n);
      queue.push_back({first + static_cast<std::int32_t>(c), p.level + 1, std::move(groups[c])});
    }
  }
  std::int32_t words = 0;
  for (Node& n : v.nodes_)
    if (n.children == 0) n.word = words++;

  // IDF (T-RO 2012 Eq. 1): log(N / n_w) over the training images; a word no image reaches by the
  // greedy descent counts as seen once.
  std::vector<std::uint32_t> images_with(static_cast<std::size_t>(words), 0);
  std::vector<std::uint32_t> last_image(static_cast<std::size_t>(words),
                                        std::numeric_limits<std::uint32_t>::max());
  std::uint32_t image_count = 0;
  for (const cv::Mat& m : images) {
    if (m.rows == 0) continue;
    for (int r = 0; r < m.rows; ++r) {
      const std::uint32_t w = v.WordOf(m.ptr(r));
      if (last_image[w] != image_count) {
        last_image[w] = image_count;
        ++images_with[w];
      }
    }
    ++image_count;
  }
  v.idf_.resize(static_cast<std::size_t>(words));
  for (std::size_t w = 0; w < v.idf_.size(); ++w)
    v.idf_[w] =
        std::log(static_cast<double>(image_count) / std::max<std::uint32_t>(1, images_with[w]));
  return v;
}

std::uint32_t Vocabulary::WordOf(const unsigned char* descriptor, int node_level,
                                 std::uint32_t* node_at_level) const {
  const Desc d = ToDesc(descriptor);
  std::size_t node = 0;
  for (int depth = 0;; ++depth) {
    if (node_at_level != nullptr && depth <= node_level)
      *node_at_level = static_cast<std::uint32_t>(node);
    if (nodes_[node].children == 0) break;
    const auto first = static_cast<std::size_t>(nodes_[node].first_child);
    std::size_t best = first;
    int best_d = std::numeric_limits<int>::max();
    for (std::size_t c = first; c < first + static_cast<std::size_t>(nodes_[node].children); ++c) {
      const int h = Hamming(d, nodes_[c].descriptor);
      if (h < best_d) {
        best_d = h;
        best = c;
      }
    }
    node = best;
  }
  return static_cast<std::uint32_t>(nodes_[node].word);
}

BowVector Vocabulary::Transform(const cv::Mat& descriptors) const {
  BowVector bow;
  if (descriptors.empty() || nodes_.empty()) return bow;
  std::vector<std::uint32_t> w(static_cast<std::size_t>(descriptors.rows));
  for (int r = 0; r < descriptors.rows; ++r)
    w[static_cast<std::size_t>(r)] = WordOf(descriptors.ptr(r));
  std::sort(w.begin(), w.end());
  // tf-idf (T-RO 2012 Eq. 1): (n_w / n) * idf_w, then L1-normalised.
  const double n = static_cast<double>(w.size());
  double sum = 0.0;
  for (std::size_t i = 0; i < w.size();) {
    std::size_t j = i;
    while (j < w.size() && w[j] == w[i]) ++j;
    const double weight = (static_cast<double>(j - i) / n) * idf_[w[i]];
    if (weight > 0.0) {
      bow.entries.emplace_back(w[i], weight);
      sum += weight;
    }
    i = j;
  }
  if (sum > 0.0)
    for (auto& e : bow.entries) e.second /= sum;
  return bow;
}

void Vocabulary::Save(const std::string& path) const {
  std::string out;
  out.reserve(kHeaderBytes + nodes_.size() * kNodeBytes + idf_.size() * 8 + 8);
  out.append(kMagic, sizeof(kMagic));
  Put<std::uint32_t>(&out, kFormatVersion);
  Put<std::uint32_t>(&out, static_cast<std::uint32_t>(branching_));
  Put<std::uint32_t>(&out, static_cast<std::uint32_t>(levels_));
  Put<std::uint32_t>(&out, static_cast<std::uint32_t>(nodes_.size()));
  Put<std::uint32_t>(&out, static_cast<std::uint32_t>(idf_.size()));
  for (const Node& n : nodes_) {
    for (std::uint64_t x : n.descriptor) Put<std::uint64_t>(&out, x);
    Put<std::int32_t>(&out, n.first_child);
    Put<std::int32_t>(&out, n.children);
  }
  for (double x : idf_) Put<double>(&out, x);
  Put<std::uint64_t>(&out, Fnv1a(out.data(), out.size()));
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) throw InputError(path, "cannot write the vocabulary file");
    f.write(out.data(), static_cast<std::streamsize>(out.size()));
    if (!f) throw InputError(path, "writing the vocabulary file failed");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    throw InputError(path, "cannot write the vocabulary file");
  }
}

Vocabulary Vocabulary::Load(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InputError(path, "cannot open the vocabulary file");
  const std::string in((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  auto fail = [&](const std::string& what) {
    throw InputError(path, "not a valid dualgrid vocabulary: " + what);
  };
  if (in.size() < kHeaderBytes + 8) fail("shorter than the header");
  if (std::memcmp(in.data(), kMagic, sizeof(kMagic)) != 0) fail("wrong magic (expected DGVOCAB)");
  std::size_t pos = sizeof(kMagic);
  const auto version = Get<std::uint32_t>(in, &pos);
  if (version != kFormatVersion)
    fail("format version " + std::to_string(version) + ", expected " +
         std::to_string(kFormatVersion));
  Vocabulary v;
  const auto k = Get<std::uint32_t>(in, &pos);
  const auto levels = Get<std::uint32_t>(in, &pos);
  const auto nodes = Get<std::uint32_t>(in, &pos);
  const auto words = Get<std::uint32_t>(in, &pos);
  if (k < 2 || k > 64 || levels < 1 || levels > 8) fail("branching or levels out of range");
  const std::size_t expected =
      kHeaderBytes + std::size_t{nodes} * kNodeBytes + std::size_t{words} * 8 + 8;
  if (nodes == 0 || words == 0 || in.size() != expected)
    fail("size " + std::to_string(in.size()) + " bytes, the header implies " +
         std::to_string(expected) + " (truncated?)");
  std::size_t check_pos = in.size() - 8;
  if (Get<std::uint64_t>(in, &check_pos) != Fnv1a(in.data(), in.size() - 8))
    fail("checksum mismatch (corrupt file)");
  v.branching_ = static_cast<int>(k);
  v.levels_ = static_cast<int>(levels);
  v.nodes_.resize(nodes);
  std::int32_t leaf_count = 0;
  for (std::uint32_t i = 0; i < nodes; ++i) {
    Node& n = v.nodes_[i];
    for (std::uint64_t& x : n.descriptor) x = Get<std::uint64_t>(in, &pos);
    n.first_child = Get<std::int32_t>(in, &pos);
    n.children = Get<std::int32_t>(in, &pos);
    if (n.children < 0 || n.children > static_cast<std::int32_t>(k)) fail("bad child count");
    if (n.children > 0 &&
        (n.first_child <= static_cast<std::int32_t>(i) ||
         static_cast<std::int64_t>(n.first_child) + n.children > static_cast<std::int64_t>(nodes)))
      fail("child index out of range at node " + std::to_string(i));
    if (n.children == 0) n.word = leaf_count++;
  }
  if (leaf_count != static_cast<std::int32_t>(words)) fail("word count does not match the leaves");
  v.idf_.resize(words);
  for (double& x : v.idf_) {
    x = Get<double>(in, &pos);
    if (!std::isfinite(x) || x < 0.0) fail("bad IDF weight");
  }
  return v;
}

PlaceDatabase::PlaceDatabase(std::shared_ptr<const Vocabulary> vocabulary, std::size_t kept_vectors)
    : vocabulary_(std::move(vocabulary)),
      kept_vectors_(kept_vectors),
      inverted_(vocabulary_ ? vocabulary_->words() : 0) {}

void PlaceDatabase::Add(KeyframeId id, const BowVector& bow) {
  if (index_.count(id) != 0) return;  // each keyframe once
  const auto entry = static_cast<std::uint32_t>(ids_.size());
  index_[id] = entry;
  ids_.push_back(id);
  std::vector<Weight>& stored = bows_.emplace_back();
  stored.reserve(bow.entries.size());
  for (const auto& [word, weight] : bow.entries) {
    stored.push_back({word, static_cast<float>(weight)});
    if (word < inverted_.size()) inverted_[word].push_back({entry, static_cast<float>(weight)});
  }
  if (kept_vectors_ > 0 && bows_.size() > kept_vectors_) {
    std::vector<Weight>().swap(bows_[bows_.size() - 1 - kept_vectors_]);
  }
}

std::size_t PlaceDatabase::MemoryBytes() const {
  std::size_t bytes = ids_.capacity() * sizeof(KeyframeId) + bows_.capacity() * sizeof(bows_[0]);
  for (const auto& b : bows_) bytes += b.capacity() * sizeof(Weight);
  bytes += inverted_.capacity() * sizeof(inverted_[0]);
  for (const auto& list : inverted_) bytes += list.capacity() * sizeof(list[0]);
  // unordered_map: one node (next pointer, key, value) per entry and one pointer per bucket.
  bytes += index_.size() * (sizeof(void*) + sizeof(KeyframeId) + sizeof(std::uint32_t)) +
           index_.bucket_count() * sizeof(void*);
  return bytes;
}

std::vector<PlaceMatch> PlaceDatabase::Query(const BowVector& bow, std::size_t max_results,
                                             KeyframeId newest) const {
  std::vector<double> score(ids_.size(), 0.0);
  std::vector<char> touched(ids_.size(), 0);
  for (const auto& [word, weight] : bow.entries) {
    if (word >= inverted_.size()) continue;
    for (const Weight& w : inverted_[word]) {
      score[w.key] += std::min(weight, static_cast<double>(w.weight));  // BowScore, word by word
      touched[w.key] = 1;
    }
  }
  std::vector<PlaceMatch> out;
  for (std::size_t e = 0; e < ids_.size(); ++e) {
    if (!touched[e] || newest < ids_[e]) continue;
    out.push_back({ids_[e], score[e]});
  }
  auto better = [](const PlaceMatch& a, const PlaceMatch& b) {
    return a.score != b.score ? a.score > b.score : a.keyframe < b.keyframe;
  };
  if (out.size() > max_results) {
    std::partial_sort(out.begin(), out.begin() + static_cast<std::ptrdiff_t>(max_results),
                      out.end(), better);
    out.resize(max_results);
  } else {
    std::sort(out.begin(), out.end(), better);
  }
  return out;
}

std::optional<BowVector> PlaceDatabase::Find(KeyframeId id) const {
  const auto it = index_.find(id);
  if (it == index_.end()) return std::nullopt;
  if (kept_vectors_ > 0 && it->second + kept_vectors_ < bows_.size()) return std::nullopt;
  BowVector bow;
  bow.entries.reserve(bows_[it->second].size());
  for (const Weight& w : bows_[it->second]) bow.entries.emplace_back(w.key, w.weight);
  return bow;
}

}  // namespace dg::tracking
