// libFuzzer target: the YAML config loader (dg::cli::Config::LoadFile) with a schema holding every
// value type, nested and top-level keys.
#include "app/config.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using dg::cli::ConfigType;
  const std::string path = dg::fuzz::WriteInput("config.yaml", data, size);
  dg::fuzz::ExpectOnlyInputError([&] {
    dg::cli::Config config({{"voxel_size_m", ConfigType::kDouble, "0.02", "voxel edge, m"},
                            {"integrator", ConfigType::kString, "weighted", "integrator"},
                            {"mesh.min_weight", ConfigType::kDouble, "1", "min weight"},
                            {"tracker.max_features", ConfigType::kInt, "1000", "features"},
                            {"tracker.use_imu", ConfigType::kBool, "false", "flag"},
                            {"a.b.c", ConfigType::kInt, "1", "deep key"}});
    config.LoadFile(path);
    config.Values();
    config.DescribeYaml();
    (void)config.GetDouble("voxel_size_m");
    (void)config.GetInt("tracker.max_features");
    (void)config.GetBool("tracker.use_imu");
  });
  return 0;
}
