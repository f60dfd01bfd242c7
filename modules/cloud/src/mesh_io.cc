// Meshes through Assimp (the only file that includes Assimp), and uniform
// area-weighted sampling of a mesh into points.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <vector>

#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <assimp/Importer.hpp>

#include "percept/cloud/io.h"

namespace percept::cloud {
namespace {

// Meshes above this magnitude (metres) get a local origin, as clouds do with
// the default ReadCloudOptions::local_origin_threshold.
constexpr double kMeshLocalOriginThreshold = 1e4;

void Collect(const aiScene& scene, const aiNode& node, const aiMatrix4x4& parent,
             std::vector<Eigen::Vector3d>* vertices, std::vector<Eigen::Vector3i>* triangles) {
  const aiMatrix4x4 transform = parent * node.mTransformation;
  for (unsigned m = 0; m < node.mNumMeshes; ++m) {
    if (node.mMeshes[m] >= scene.mNumMeshes) continue;
    const aiMesh* mesh = scene.mMeshes[node.mMeshes[m]];
    if (mesh == nullptr || mesh->mVertices == nullptr) continue;
    const int base = static_cast<int>(vertices->size());
    for (unsigned v = 0; v < mesh->mNumVertices; ++v) {
      const aiVector3D& a = mesh->mVertices[v];
      // Transform in double: a * b with aiMatrix4x4 would round to float.
      Eigen::Vector3d p;
      for (int r = 0; r < 3; ++r) {
        p[r] = static_cast<double>(transform[r][0]) * a.x +
               static_cast<double>(transform[r][1]) * a.y +
               static_cast<double>(transform[r][2]) * a.z + static_cast<double>(transform[r][3]);
      }
      vertices->push_back(p);
    }
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const aiFace& face = mesh->mFaces[f];
      if (face.mNumIndices != 3) continue;  // points and lines
      if (face.mIndices[0] >= mesh->mNumVertices || face.mIndices[1] >= mesh->mNumVertices ||
          face.mIndices[2] >= mesh->mNumVertices) {
        continue;
      }
      triangles->emplace_back(base + static_cast<int>(face.mIndices[0]),
                              base + static_cast<int>(face.mIndices[1]),
                              base + static_cast<int>(face.mIndices[2]));
    }
  }
  for (unsigned c = 0; c < node.mNumChildren; ++c) {
    if (node.mChildren[c] != nullptr) Collect(scene, *node.mChildren[c], transform, vertices, triangles);
  }
}

double TriangleArea(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  return 0.5 * (b - a).cross(c - a).norm();
}

}  // namespace

double Mesh::Area() const {
  double area = 0;
  for (Eigen::Index t = 0; t < triangles.cols(); ++t) {
    area += TriangleArea(vertices.col(triangles(0, t)), vertices.col(triangles(1, t)),
                         vertices.col(triangles(2, t)));
  }
  return area;
}

StatusOr<Mesh> ReadMesh(const std::string& path, Units units) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return NotFound(path + ": no such file");
  if (std::filesystem::is_directory(path, ec)) {
    return IoError(path + ": is a folder, expected a mesh file");
  }
  if (std::filesystem::file_size(path, ec) == 0 && !ec) {
    return ParseError(path + ": the file is empty (0 bytes), expected a mesh (PLY, OBJ, STL, OFF)");
  }
  Assimp::Importer importer;
  const aiScene* scene =
      importer.ReadFile(path, aiProcess_Triangulate | aiProcess_JoinIdenticalVertices);
  if (scene == nullptr || scene->mRootNode == nullptr) {
    const char* why = importer.GetErrorString();
    return ParseError(path + ": cannot read the mesh: " +
                      (why != nullptr && *why != '\0' ? std::string(why) : "unknown reason"));
  }
  std::vector<Eigen::Vector3d> vertices;
  std::vector<Eigen::Vector3i> triangles;
  Collect(*scene, *scene->mRootNode, aiMatrix4x4(), &vertices, &triangles);
  if (triangles.empty()) {
    return ParseError(path + ": expected a mesh with triangles, found none (" +
                      std::to_string(scene->mNumMeshes) + " meshes, " +
                      std::to_string(vertices.size()) + " vertices)");
  }
  Mesh mesh;
  mesh.vertices.resize(3, static_cast<Eigen::Index>(vertices.size()));
  const double scale = MetresPerUnit(units);
  for (size_t i = 0; i < vertices.size(); ++i) {
    mesh.vertices.col(static_cast<Eigen::Index>(i)) = vertices[i] * scale;
  }
  mesh.triangles.resize(3, static_cast<Eigen::Index>(triangles.size()));
  for (size_t t = 0; t < triangles.size(); ++t) {
    mesh.triangles.col(static_cast<Eigen::Index>(t)) = triangles[t];
  }
  if (!mesh.vertices.allFinite()) {
    return ParseError(path + ": the mesh has vertices with NaN or infinite coordinates");
  }
  const Eigen::Vector3d lo = mesh.vertices.rowwise().minCoeff();
  const Eigen::Vector3d hi = mesh.vertices.rowwise().maxCoeff();
  if (std::max(lo.cwiseAbs().maxCoeff(), hi.cwiseAbs().maxCoeff()) > kMeshLocalOriginThreshold) {
    mesh.origin = (0.5 * (lo + hi)).array().round().matrix();
    mesh.vertices.colwise() -= mesh.origin;
  }
  return mesh;
}

PointSet SampleMesh(const Mesh& mesh, size_t count, uint64_t seed) {
  PointSet out;
  out.origin = mesh.origin;
  const Eigen::Index nt = mesh.triangles.cols();
  if (count == 0 || nt == 0) return out;
  std::vector<double> cumulative(static_cast<size_t>(nt));
  std::vector<Eigen::Vector3f> normals(static_cast<size_t>(nt));
  double total = 0;
  for (Eigen::Index t = 0; t < nt; ++t) {
    const Eigen::Vector3d a = mesh.vertices.col(mesh.triangles(0, t));
    const Eigen::Vector3d b = mesh.vertices.col(mesh.triangles(1, t));
    const Eigen::Vector3d c = mesh.vertices.col(mesh.triangles(2, t));
    const Eigen::Vector3d cross = (b - a).cross(c - a);
    const double norm = cross.norm();
    total += 0.5 * norm;
    cumulative[static_cast<size_t>(t)] = total;
    normals[static_cast<size_t>(t)] =
        norm > 0 ? Eigen::Vector3f((cross / norm).cast<float>()) : Eigen::Vector3f::Zero();
  }
  const auto n = static_cast<Eigen::Index>(count);
  out.positions.resize(3, n);
  out.normals.resize(3, n);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (Eigen::Index i = 0; i < n; ++i) {
    size_t t = 0;
    if (total > 0) {
      const double u = unit(rng) * total;
      t = static_cast<size_t>(std::upper_bound(cumulative.begin(), cumulative.end(), u) -
                              cumulative.begin());
      t = std::min(t, static_cast<size_t>(nt - 1));
    } else {  // every triangle is degenerate: pick uniformly
      t = static_cast<size_t>(unit(rng) * static_cast<double>(nt));
      t = std::min(t, static_cast<size_t>(nt - 1));
    }
    const auto ti = static_cast<Eigen::Index>(t);
    const Eigen::Vector3d a = mesh.vertices.col(mesh.triangles(0, ti));
    const Eigen::Vector3d b = mesh.vertices.col(mesh.triangles(1, ti));
    const Eigen::Vector3d c = mesh.vertices.col(mesh.triangles(2, ti));
    // Uniform on the triangle: s = sqrt(r1) makes the density area-uniform.
    const double s = std::sqrt(unit(rng));
    const double r2 = unit(rng);
    out.positions.col(i) = (1.0 - s) * a + s * (1.0 - r2) * b + s * r2 * c;
    out.normals.col(i) = normals[t];
  }
  return out;
}

}  // namespace percept::cloud
