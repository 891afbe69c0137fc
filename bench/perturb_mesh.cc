// dg_perturb_mesh IN.ply OUT.ply SIGMA_M [SEED] [--cloud CLOUD.ply]: moves every vertex by an
// isotropic Gaussian offset of SIGMA_M per axis; --cloud also writes the moved vertices alone as a
// point cloud. Used by bench/cloudcompare_crosscheck.sh.

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <random>
#include <string>

#include "io/ply.h"

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: dg_perturb_mesh IN.ply OUT.ply SIGMA_M [SEED]\n");
    return 2;
  }
  try {
    dg::Mesh mesh = dg::ReadPly(argv[1]);
    const double sigma = std::atof(argv[3]);
    std::mt19937_64 rng(argc > 4 ? std::strtoull(argv[4], nullptr, 10) : 1);
    std::normal_distribution<float> n(0.0f, static_cast<float>(sigma));
    for (auto& v : mesh.vertices) v += Eigen::Vector3f(n(rng), n(rng), n(rng));
    mesh.colors.clear();
    mesh.normals.clear();
    dg::WritePly(argv[2], mesh);
    if (argc > 6 && std::string(argv[5]) == "--cloud") {
      mesh.faces.clear();
      dg::WritePly(argv[6], mesh);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 2;
  }
  return 0;
}
