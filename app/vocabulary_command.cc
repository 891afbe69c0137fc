// `dualgrid vocabulary`: trains the place-recognition vocabulary (tracking/place_recognition.h)
// from the ORB descriptors of a dataset's left images, with the tracker's feature extractor, and
// writes it as a binary file (docs/tracking.md "Loop closure").

#include <chrono>
#include <cstdio>

#include "app/commands.h"
#include "core/error.h"
#include "core/log.h"
#include "io/dataset_reader.h"
#include "tracking/features.h"
#include "tracking/place_recognition.h"

namespace dg::cli {

void AddVocabularyCommand(CLI::App* app, VocabularyArgs* args) {
  CLI::App* sub = app->add_subcommand(
      "vocabulary",
      "Train the bag-of-words vocabulary for loop closure from a dataset's ORB descriptors");
  sub->add_option("--data", args->data, "Dataset folder (left / grey images are used)")->required();
  sub->add_option("--out", args->out, "Vocabulary file to write (binary)")->required();
  sub->add_option("--max-frames", args->max_frames,
                  "Use at most this many frames, evenly spread over the sequence (0 = all)")
      ->capture_default_str();
  sub->add_option("--branching", args->branching, "Children per tree node (k)")
      ->capture_default_str();
  sub->add_option("--levels", args->levels, "Tree depth (L): at most k^L words")
      ->capture_default_str();
  sub->add_option("--max-descriptors", args->max_descriptors,
                  "Cluster at most this many descriptors, an even subsample (0 = all)")
      ->capture_default_str();
  sub->add_option("--seed", args->seed, "Seed of the k-means++ seeding")->capture_default_str();
  sub->add_option("--format", args->format, "Dataset layout (default: detect)");
  args->command = sub;
}

int RunVocabulary(const VocabularyArgs& args) {
  if (args.max_frames < 0) throw InputError(ErrorContext{"", 0, "--max-frames"}, "must be >= 0");
  tracking::VocabularyOptions options;
  options.branching = args.branching;
  options.levels = args.levels;
  options.max_descriptors = args.max_descriptors;
  options.seed = args.seed;
  options.Check();

  DatasetOptions dataset_options;
  dataset_options.load_color = false;
  std::optional<DatasetType> type;
  if (!args.format.empty()) type = ParseDatasetType(args.format);
  const auto reader = OpenDataset(args.data, dataset_options, type);
  const std::size_t total = reader->Size();
  const std::size_t used =
      args.max_frames > 0 ? std::min(total, static_cast<std::size_t>(args.max_frames)) : total;
  if (used == 0) throw InputError(args.data, "the dataset has no frames");

  const auto start = std::chrono::steady_clock::now();
  const tracking::FeatureExtractor extractor{tracking::FeatureOptions()};
  std::vector<cv::Mat> descriptors;
  std::size_t count = 0;
  for (std::size_t i = 0; i < used; ++i) {
    const std::size_t index = used == total ? i : i * total / used;
    const Frame frame = reader->Read(index);
    if (frame.gray.empty()) throw InputError(frame.source, "frame has no grey image");
    tracking::Features f = extractor.Extract(frame.gray);
    count += f.size();
    descriptors.push_back(f.descriptors);
  }
  const auto extracted = std::chrono::steady_clock::now();
  Log().info("vocabulary: {} descriptors from {} frames, training k={} L={}", count, used,
             options.branching, options.levels);
  const tracking::Vocabulary vocabulary = tracking::Vocabulary::Train(descriptors, options);
  vocabulary.Save(args.out);
  const auto done = std::chrono::steady_clock::now();
  std::printf(
      "vocabulary: %zu frames, %zu descriptors, %zu words, %zu nodes (k=%d, L=%d); features %.1f "
      "s, training %.1f s; wrote %s\n",
      used, count, vocabulary.words(), vocabulary.nodes(), options.branching, options.levels,
      std::chrono::duration<double>(extracted - start).count(),
      std::chrono::duration<double>(done - extracted).count(), args.out.c_str());
  return kExitOk;
}

}  // namespace dg::cli
