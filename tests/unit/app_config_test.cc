// The config loader: defaults, files, --set overrides, and errors that name file, line and key.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "app/config.h"
#include "app/mapping_setup.h"
#include "core/error.h"
#include "tests/support/test_support.h"

namespace dg::cli {
namespace {

using ::testing::HasSubstr;

std::vector<ConfigKey> Schema() {
  return {{"integrator", ConfigType::kString, "weighted", "integrator name"},
          {"voxel_size_m", ConfigType::kDouble, "0.02", "voxel edge, m"},
          {"max_frames", ConfigType::kInt, "0", "frame limit"},
          {"mesh.min_weight", ConfigType::kDouble, "0", "min weight"},
          {"refresh.enabled", ConfigType::kBool, "true", "refresh on/off"}};
}

std::string ErrorOf(const std::function<void()>& f) { return test::InputErrorMessage(f); }

TEST(Config, DefaultsFileAndOverrides) {
  test::TempDir dir;
  test::WriteTextFile(dir / "c.yaml",
                      "integrator: rls\nmesh:\n  min_weight: 2.5\nrefresh:\n  enabled: false\n");
  Config c(Schema());
  EXPECT_DOUBLE_EQ(c.GetDouble("voxel_size_m"), 0.02);
  c.LoadFile(dir / "c.yaml");
  EXPECT_EQ(c.GetString("integrator"), "rls");
  EXPECT_DOUBLE_EQ(c.GetDouble("mesh.min_weight"), 2.5);
  EXPECT_FALSE(c.GetBool("refresh.enabled"));
  EXPECT_EQ(c.Sources().at("mesh.min_weight"), dir / "c.yaml:3");
  c.Set("voxel_size_m=0.01");
  c.Set("max_frames=40");
  EXPECT_DOUBLE_EQ(c.GetDouble("voxel_size_m"), 0.01);
  EXPECT_EQ(c.GetInt("max_frames"), 40);
  EXPECT_EQ(c.Sources().at("voxel_size_m"), "--set");
}

TEST(Config, DescribeYamlLoadsBackToTheSameValues) {
  test::TempDir dir;
  Config c(Schema());
  c.Set("voxel_size_m=0.05");
  test::WriteTextFile(dir / "d.yaml", c.DescribeYaml());
  Config d(Schema());
  d.LoadFile(dir / "d.yaml");
  EXPECT_EQ(d.Values(), c.Values());
}

TEST(Config, UnknownKeyNamesFileLineAndKey) {
  test::TempDir dir;
  test::WriteTextFile(dir / "c.yaml", "integrator: rls\nmesh:\n  min_wieght: 2\n");
  Config c(Schema());
  const std::string e = ErrorOf([&] { c.LoadFile(dir / "c.yaml"); });
  EXPECT_THAT(e, HasSubstr(dir / "c.yaml:3"));
  EXPECT_THAT(e, HasSubstr("mesh.min_wieght"));
  EXPECT_THAT(e, HasSubstr("unknown key"));
}

TEST(Config, WrongTypesAndMalformedInput) {
  test::TempDir dir;
  Config c(Schema());
  test::WriteTextFile(dir / "a.yaml", "voxel_size_m: two\n");
  EXPECT_THAT(ErrorOf([&] { c.LoadFile(dir / "a.yaml"); }), HasSubstr("expected a number"));
  test::WriteTextFile(dir / "b.yaml", "max_frames: 2.5\n");
  EXPECT_THAT(ErrorOf([&] { c.LoadFile(dir / "b.yaml"); }), HasSubstr("expected an integer"));
  test::WriteTextFile(dir / "d.yaml", "refresh:\n  enabled: maybe\n");
  EXPECT_THAT(ErrorOf([&] { c.LoadFile(dir / "d.yaml"); }), HasSubstr("true or false"));
  test::WriteTextFile(dir / "e.yaml", "integrator: [a, b]\n");
  EXPECT_THAT(ErrorOf([&] { c.LoadFile(dir / "e.yaml"); }), HasSubstr("single value"));
  test::WriteTextFile(dir / "f.yaml", "integrator: rls\n  bad: indent\n");
  EXPECT_THAT(ErrorOf([&] { c.LoadFile(dir / "f.yaml"); }), HasSubstr("f.yaml:"));
  EXPECT_THAT(ErrorOf([&] { c.LoadFile(dir / "missing.yaml"); }), HasSubstr("missing.yaml"));
  // Found by fuzz_config (CI, 2026-12-13): a complex key used to escape as YAML::BadConversion.
  test::WriteTextFile(dir / "g.yaml", "voxel_size_m:\n ? min_weight: 4.\n");
  EXPECT_THAT(ErrorOf([&] { c.LoadFile(dir / "g.yaml"); }), HasSubstr("plain name"));
  test::WriteTextFile(dir / "h.yaml", "? [a, b]\n: 1\n");
  EXPECT_THAT(ErrorOf([&] { c.LoadFile(dir / "h.yaml"); }), HasSubstr("h.yaml:1"));
  EXPECT_THAT(ErrorOf([&] { c.Set("voxel_size_m"); }), HasSubstr("key=value"));
  EXPECT_THAT(ErrorOf([&] { c.Set("nokey=1"); }), HasSubstr("nokey"));
  EXPECT_THAT(ErrorOf([&] { c.Set("voxel_size_m=nan"); }), HasSubstr("expected a number"));
}

TEST(MappingConfig, DefaultsAreTheIntegratorDefaultsAndSetReachesTheOptions) {
  // `dualgrid bench integrate` builds its integrators from this schema: with no --set they must
  // be the integrators a caller of MakeIntegrator(name, {}) gets.
  Config c(pipeline::MappingConfigSchema());
  EXPECT_EQ(mapping::DescribeOptions(pipeline::IntegratorOptionsFrom(c)),
            mapping::DescribeOptions(mapping::IntegratorOptions{}));
  c.Load("", {"rfusion.block_sweeps=3", "rfusion.iterations=2"});
  const mapping::IntegratorOptions o = pipeline::IntegratorOptionsFrom(c);
  EXPECT_EQ(o.rfusion_block_sweeps, 3);
  EXPECT_EQ(o.rfusion_iterations, 2);
  EXPECT_THAT(ErrorOf([&] { c.Set("rfusion.block_sweeps=two"); }),
              HasSubstr("rfusion.block_sweeps"));
}

}  // namespace
}  // namespace dg::cli
