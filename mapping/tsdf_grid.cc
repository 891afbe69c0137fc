#include "mapping/tsdf_grid.h"

#include <openvdb/io/Stream.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <utility>

#include "core/error.h"
#include "core/file_sync.h"
#include "mapping/vdb_types.h"

namespace dg::mapping {

namespace {

constexpr std::int32_t kFormatVersion = 1;
constexpr const char* kVoxelSizeKey = "voxel_size_m";
constexpr const char* kTruncationKey = "truncation_m";
constexpr const char* kFormatKey = "dg_format_version";

bool IsReservedKey(const std::string& key) {
  return key == kVoxelSizeKey || key == kTruncationKey || key == kFormatKey;
}

std::unique_ptr<TsdfGrid::Impl> MakeImpl(const TsdfGridOptions& options) {
  openvdb::initialize();  // thread safe, returns at once after the first call
  auto impl = std::make_unique<TsdfGrid::Impl>();
  impl->options = options;
  const auto transform = MakeVoxelTransform(options.voxel_size_m);
  impl->tsdf = openvdb::FloatGrid::create(kTsdfBackground);
  impl->tsdf->setName("tsdf");
  impl->tsdf->setTransform(transform);
  impl->weight = openvdb::FloatGrid::create(kWeightBackground);
  impl->weight->setName("weight");
  impl->weight->setTransform(transform->copy());
  if (options.use_color) {
    impl->color = openvdb::Int32Grid::create(kColorBackground);
    impl->color->setName("color");
    impl->color->setTransform(transform->copy());
  }
  return impl;
}

}  // namespace

openvdb::math::Transform::Ptr MakeVoxelTransform(double voxel_size_m) {
  auto transform = openvdb::math::Transform::createLinearTransform(voxel_size_m);
  transform->postTranslate(openvdb::Vec3d(0.5 * voxel_size_m));
  return transform;
}

void TsdfGridOptions::Check() const {
  if (!std::isfinite(voxel_size_m) || voxel_size_m <= 0.0) {
    throw InputError(
        ErrorContext{"", 0, kVoxelSizeKey},
        "must be a finite positive length in metres, got " + std::to_string(voxel_size_m));
  }
  if (!std::isfinite(truncation_m) || truncation_m < voxel_size_m) {
    throw InputError(ErrorContext{"", 0, kTruncationKey},
                     "must be a finite length >= voxel_size_m (" + std::to_string(voxel_size_m) +
                         " m), got " + std::to_string(truncation_m));
  }
}

TsdfGrid::TsdfGrid(const TsdfGridOptions& options) {
  options.Check();
  impl_ = MakeImpl(options);
}

TsdfGrid::TsdfGrid(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
TsdfGrid::~TsdfGrid() = default;
TsdfGrid::TsdfGrid(TsdfGrid&&) noexcept = default;
TsdfGrid& TsdfGrid::operator=(TsdfGrid&&) noexcept = default;

TsdfGrid TsdfGrid::Clone() const {
  auto impl = std::make_unique<Impl>();
  impl->options = impl_->options;
  // Grid::deepCopy copies the transform through Transform's constructor, which re-derives a
  // linear map from its matrix (the voxel size and the inverse scales change in the last bit),
  // so a clone would map world points to voxels slightly differently from the original (a
  // resumed run then differed from an uninterrupted one). The clone shares the original's
  // transforms instead: they are never modified after construction.
  impl->tsdf = impl_->tsdf->deepCopy();
  impl->tsdf->setTransform(impl_->tsdf->transformPtr());
  impl->weight = impl_->weight->deepCopy();
  impl->weight->setTransform(impl_->weight->transformPtr());
  if (impl_->color) {
    impl->color = impl_->color->deepCopy();
    impl->color->setTransform(impl_->color->transformPtr());
  }
  impl->metadata = impl_->metadata;
  return TsdfGrid(std::move(impl));
}

const TsdfGridOptions& TsdfGrid::options() const { return impl_->options; }

std::size_t TsdfGrid::ActiveVoxelCount() const {
  return static_cast<std::size_t>(impl_->tsdf->activeVoxelCount());
}

std::size_t TsdfGrid::BlockCount() const {
  return static_cast<std::size_t>(impl_->tsdf->tree().leafCount());
}

std::size_t TsdfGrid::MemoryBytes() const {
  std::size_t bytes = impl_->tsdf->tree().memUsage() + impl_->weight->tree().memUsage();
  if (impl_->color) bytes += impl_->color->tree().memUsage();
  return bytes;
}

double TsdfGrid::BytesPerVoxel() const {
  const std::size_t voxels = AllocatedVoxelCount();
  return voxels == 0 ? 0.0 : static_cast<double>(MemoryBytes()) / static_cast<double>(voxels);
}

Eigen::Vector3d TsdfGrid::VoxelCenter(const Eigen::Vector3i& ijk) const {
  return (ijk.cast<double>() + Eigen::Vector3d::Constant(0.5)) * voxel_size_m();
}

Eigen::Vector3i TsdfGrid::VoxelIndex(const Eigen::Vector3d& p_w) const {
  const Eigen::Vector3d q = p_w / voxel_size_m();
  return Eigen::Vector3i(static_cast<int>(std::floor(q.x())), static_cast<int>(std::floor(q.y())),
                         static_cast<int>(std::floor(q.z())));
}

std::optional<VoxelData> TsdfGrid::GetVoxel(const Eigen::Vector3i& ijk) const {
  const openvdb::Coord c(ijk.x(), ijk.y(), ijk.z());
  float tsdf = 0.0f;
  if (!impl_->tsdf->tree().probeValue(c, tsdf)) return std::nullopt;
  VoxelData v;
  v.tsdf = tsdf;
  v.weight = impl_->weight->tree().getValue(c);
  if (impl_->color) v.color = UnpackColor(impl_->color->tree().getValue(c));
  return v;
}

void TsdfGrid::ForEachObservedVoxel(
    const std::function<void(const Eigen::Vector3i&, const VoxelData&)>& fn) const {
  const auto& weight_tree = impl_->weight->tree();
  const ColorTree* color_tree = impl_->color ? &impl_->color->tree() : nullptr;
  for (auto leaf = impl_->tsdf->tree().cbeginLeaf(); leaf; ++leaf) {
    const WeightLeaf* weight_leaf = weight_tree.probeConstLeaf(leaf->origin());
    const ColorLeaf* color_leaf = color_tree ? color_tree->probeConstLeaf(leaf->origin()) : nullptr;
    for (auto it = leaf->cbeginValueOn(); it; ++it) {
      const openvdb::Coord c = it.getCoord();
      VoxelData v;
      v.tsdf = *it;
      v.weight = weight_leaf ? weight_leaf->getValue(it.pos()) : kWeightBackground;
      if (color_leaf) v.color = UnpackColor(color_leaf->getValue(it.pos()));
      fn(Eigen::Vector3i(c.x(), c.y(), c.z()), v);
    }
  }
}

void TsdfGrid::SetMetadata(const std::string& key, const std::string& value) {
  if (key.empty() || IsReservedKey(key)) {
    throw std::invalid_argument("TsdfGrid::SetMetadata: reserved or empty key '" + key + "'");
  }
  impl_->metadata[key] = value;
}

std::string TsdfGrid::GetMetadata(const std::string& key) const {
  const auto it = impl_->metadata.find(key);
  return it == impl_->metadata.end() ? std::string() : it->second;
}

const std::map<std::string, std::string>& TsdfGrid::metadata() const { return impl_->metadata; }

void TsdfGrid::Save(const std::string& path) const {
  openvdb::GridCPtrVec grids{impl_->tsdf, impl_->weight};
  if (impl_->color) grids.push_back(impl_->color);
  openvdb::MetaMap meta;
  meta.insertMeta(kFormatKey, openvdb::Int32Metadata(kFormatVersion));
  meta.insertMeta(kVoxelSizeKey, openvdb::DoubleMetadata(impl_->options.voxel_size_m));
  meta.insertMeta(kTruncationKey, openvdb::DoubleMetadata(impl_->options.truncation_m));
  for (const auto& [key, value] : impl_->metadata) {
    meta.insertMeta(key, openvdb::StringMetadata(value));
  }
  // Atomic: write a temporary beside the target, then rename (docs/architecture.md "Outputs").
  static std::atomic<unsigned long> counter{0};
  const std::string tmp =
      path + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
  // Through our own stream: openvdb::io::File does not check its stream, so a full disk left a
  // truncated file that was renamed into place as if complete (found by the run's
  // file-size-limit test). io::File reads what io::Stream writes.
  try {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error(std::string("cannot create: ") + std::strerror(errno));
    openvdb::io::Stream(out).write(grids, meta);
    out.flush();
    if (!out) throw std::runtime_error(std::string("write failed: ") + std::strerror(errno));
    out.close();
    if (!out) throw std::runtime_error(std::string("close failed: ") + std::strerror(errno));
    SyncFileToDisk(tmp);  // on disk before the rename (core/file_sync.h)
  } catch (const std::exception& e) {
    std::remove(tmp.c_str());
    throw InputError(path, std::string("cannot write the VDB file: ") + e.what());
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    throw InputError(path, "cannot rename the temporary VDB file into place");
  }
  SyncParentFolder(path);
}

TsdfGrid TsdfGrid::Load(const std::string& path) {
  openvdb::initialize();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw InputError(path, "VDB file not found");
  }
  auto impl = std::make_unique<Impl>();
  try {
    openvdb::io::File file(path);
    file.open(/*delayLoad=*/false);  // everything in memory: memUsage() and raw buffers are real
    const openvdb::MetaMap::Ptr meta = file.getMetadata();
    const auto version = meta->getMetadata<openvdb::Int32Metadata>(kFormatKey);
    const auto voxel = meta->getMetadata<openvdb::DoubleMetadata>(kVoxelSizeKey);
    const auto trunc = meta->getMetadata<openvdb::DoubleMetadata>(kTruncationKey);
    if (!version || !voxel || !trunc) {
      throw InputError(path, std::string("not a dualgrid TSDF file: file metadata needs int ") +
                                 kFormatKey + " and doubles " + kVoxelSizeKey + ", " +
                                 kTruncationKey);
    }
    if (version->value() != kFormatVersion) {
      throw InputError(path, "unsupported dg_format_version " + std::to_string(version->value()) +
                                 " (expected " + std::to_string(kFormatVersion) + ")");
    }
    impl->options.voxel_size_m = voxel->value();
    impl->options.truncation_m = trunc->value();
    try {
      impl->options.Check();
    } catch (const InputError& e) {
      throw InputError(ErrorContext{path, 0, e.context().key}, e.reason());
    }
    for (auto it = meta->beginMeta(); it != meta->endMeta(); ++it) {
      if (IsReservedKey(it->first)) continue;
      if (const auto s = openvdb::DynamicPtrCast<openvdb::StringMetadata>(it->second)) {
        impl->metadata[it->first] = s->value();
      }
    }
    auto read = [&](const char* name, bool required) -> openvdb::GridBase::Ptr {
      if (!file.hasGrid(name)) {
        if (required) throw InputError(path, std::string("missing grid '") + name + "'");
        return nullptr;
      }
      return file.readGrid(name);
    };
    impl->tsdf = openvdb::gridPtrCast<openvdb::FloatGrid>(read("tsdf", true));
    impl->weight = openvdb::gridPtrCast<openvdb::FloatGrid>(read("weight", true));
    if (!impl->tsdf || !impl->weight) {
      throw InputError(path, "grids 'tsdf' and 'weight' must be float grids");
    }
    if (auto color = read("color", false)) {
      impl->color = openvdb::gridPtrCast<openvdb::Int32Grid>(color);
      if (!impl->color) throw InputError(path, "grid 'color' must be an int32 grid");
    }
    file.close();
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    throw InputError(path, std::string("cannot read the VDB file: ") + e.what());
  }
  impl->options.use_color = impl->color != nullptr;
  const auto expected = MakeVoxelTransform(impl->options.voxel_size_m);
  for (const openvdb::GridBase* g : {static_cast<const openvdb::GridBase*>(impl->tsdf.get()),
                                     static_cast<const openvdb::GridBase*>(impl->weight.get()),
                                     static_cast<const openvdb::GridBase*>(impl->color.get())}) {
    if (g && g->transform() != *expected) {
      throw InputError(path, "grid '" + g->getName() +
                                 "' has a transform other than voxel centres at (ijk + 0.5) * " +
                                 std::to_string(impl->options.voxel_size_m) + " m");
    }
  }
  if (!impl->tsdf->tree().hasSameTopology(impl->weight->tree()) ||
      (impl->color && !impl->tsdf->tree().hasSameTopology(impl->color->tree()))) {
    throw InputError(path, "grids 'tsdf', 'weight' and 'color' must share one topology");
  }
  return TsdfGrid(std::move(impl));
}

GridDifference CompareGrids(const TsdfGrid& a, const TsdfGrid& b) {
  GridDifference d;
  const TsdfGrid::Impl& ia = a.impl();
  const TsdfGrid::Impl& ib = b.impl();
  openvdb::tree::ValueAccessor<const TsdfTree> b_tsdf(ib.tsdf->tree());
  openvdb::tree::ValueAccessor<const WeightTree> b_weight(ib.weight->tree());
  const bool color = ia.color && ib.color;
  double sum_abs_tsdf = 0.0;
  for (auto leaf = ia.tsdf->tree().cbeginLeaf(); leaf; ++leaf) {
    const WeightLeaf* wa = ia.weight->tree().probeConstLeaf(leaf->origin());
    const TsdfLeaf* tb = b_tsdf.probeConstLeaf(leaf->origin());
    const WeightLeaf* wb = b_weight.probeConstLeaf(leaf->origin());
    const ColorLeaf* ca = color ? ia.color->tree().probeConstLeaf(leaf->origin()) : nullptr;
    const ColorLeaf* cb = color ? ib.color->tree().probeConstLeaf(leaf->origin()) : nullptr;
    for (auto it = leaf->cbeginValueOn(); it; ++it) {
      const openvdb::Index n = it.pos();
      if (tb == nullptr || !tb->isValueOn(n)) {
        ++d.only_in_a;
        continue;
      }
      ++d.common_voxels;
      const double dd = std::abs(static_cast<double>(*it) - tb->getValue(n));
      sum_abs_tsdf += dd;
      d.max_abs_tsdf = std::max(d.max_abs_tsdf, dd);
      const double w_a = wa ? wa->getValue(n) : 0.0, w_b = wb ? wb->getValue(n) : 0.0;
      if (w_b > 0.0) d.max_rel_weight = std::max(d.max_rel_weight, std::abs(w_a - w_b) / w_b);
      if (ca && cb) {
        const Color8 x = UnpackColor(ca->getValue(n)), y = UnpackColor(cb->getValue(n));
        for (int k = 0; k < 3; ++k) {
          d.max_abs_color =
              std::max(d.max_abs_color, std::abs(static_cast<int>(x[k]) - static_cast<int>(y[k])));
        }
      }
    }
  }
  d.only_in_b = b.ActiveVoxelCount() - d.common_voxels;
  if (d.common_voxels > 0) d.mean_abs_tsdf = sum_abs_tsdf / static_cast<double>(d.common_voxels);
  return d;
}

}  // namespace dg::mapping
