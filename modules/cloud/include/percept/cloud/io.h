// Point-cloud and mesh files.
//
// Clouds: PLY (ascii, binary_little_endian, binary_big_endian; any element
// order; elements other than `vertex`, such as the Stanford scans'
// `range_grid` lists, are skipped), PCD v0.5-0.7 (ascii, binary,
// binary_compressed) and XYZ/TXT (whitespace- or comma-separated columns).
// Meshes: PLY, OBJ, STL and OFF through Assimp, turned into points by
// area-weighted uniform sampling (SampleMesh).
//
// Every error names the file, the position (line:col for text, byte offset
// for binary data) and what was expected. Positions are converted to metres
// (`units`) and, when their magnitude exceeds `local_origin_threshold`, moved
// to a local origin (PointSet::origin) so that float precision is kept;
// writers add the origin back.
//
// Attributes read:
//   PLY vertex properties: x y z (required); nx ny nz (or normal_x ...);
//     red green blue (or diffuse_red ...; float channels are 0..1 and scaled
//     to 0..255); intensity or scalar_intensity; label or scalar_label. Any
//     other property (confidence, alpha, lists, ...) is skipped but listed
//     in CloudFileInfo::fields.
//   PCD fields: x y z; normal_x normal_y normal_z; rgb or rgba (a packed
//     uint32 0x??RRGGBB, whether TYPE says F or U; in ASCII an unsigned
//     integer, as PCL writes it, or a float whose bits are the colour);
//     intensity; label. Others (and `_` padding, COUNT > 1 fields such as
//     histograms) are skipped. VIEWPOINT is reported, not applied.
//   XYZ/TXT/PTS/CSV, one point per line; separators are spaces, tabs and
//     commas; blank lines and lines starting with '#' or '//' are skipped.
//     The columns are decided as follows:
//     1. A header names them: either the first non-comment line when its
//        first word is not a number ("X,Y,Z,Classification"), or the last
//        comment line before the data whose words start with x y z and whose
//        word count equals the column count ("# x y z intensity", which is
//        what WriteCloud writes). Names (any case): x y z; nx ny nz /
//        normal_x...; r g b / red green blue; i / intensity /
//        scalar_intensity; label / class / classification / scalar_label.
//        Other names are skipped. Without x, y and z it is an error.
//     2. Without a header, by the number of columns:
//          3  x y z
//          4  x y z label      when every 4th value is an integer (e.g. the
//                              ISPRS reference files: X Y Z 0/1),
//             x y z intensity  otherwise;
//          6  x y z r g b      when columns 4-6 are all integers in 0..255,
//             x y z nx ny nz   otherwise;
//          7  x y z intensity r g b  (Leica PTS) when columns 5-7 are all
//                              integers in 0..255, else x y z only;
//          other counts >= 3: x y z, the rest skipped ("column4", ...).
//     A first line holding a single integer (the PTS point count) is
//     skipped. Every data line must have the same number of columns.
//
// A file that declares no points is an error, and so is one whose points are
// all non-finite when drop_non_finite is set ("no finite points").
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::cloud {

enum class CloudFormat { kAuto, kPly, kPcd, kXyz };
enum class Units { kMetres, kCentimetres, kMillimetres };

// "m", "cm", "mm" (also "metres", "meters", ...). InvalidArgument otherwise.
StatusOr<Units> UnitsFromName(const std::string& name);
const char* UnitsName(Units units);  // "m", "cm", "mm"
double MetresPerUnit(Units units);   // 1, 0.01, 0.001

// kAuto picks by extension: .ply, .pcd, .xyz/.txt/.pts/.csv. InvalidArgument
// for an unknown extension.
StatusOr<CloudFormat> FormatForPath(const std::string& path, CloudFormat requested);

struct ReadCloudOptions {
  CloudFormat format = CloudFormat::kAuto;
  // Units of the coordinates in the file; positions come back in metres.
  Units units = Units::kMetres;
  // Drop points with a NaN or infinite coordinate (organized PCD clouds mark
  // missing pixels this way). The count is reported in CloudFileInfo.
  bool drop_non_finite = true;
  // When any |coordinate| exceeds this (metres), positions are stored
  // relative to a local origin (the bounding-box centre rounded to 1 m).
  double local_origin_threshold = 1e4;
};

// What the file said, for reports and warnings.
struct CloudFileInfo {
  std::string format;  // "ply binary_little_endian", "pcd binary_compressed", "xyz", ...
  // PLY: the vertex properties; PCD: FIELDS; XYZ: the header's names, or the
  // names the column rule gave ("x", "y", "z", "label", ...).
  std::vector<std::string> fields;
  size_t points_in_file = 0;   // before dropping non-finite points
  size_t non_finite_dropped = 0;
  int width = 0, height = 0;   // PCD organisation (height 1: unorganized); others n x 1
  bool has_viewpoint = false;  // PCD VIEWPOINT other than the identity
};

StatusOr<PointSet> ReadCloud(const std::string& path, const ReadCloudOptions& options = {},
                             CloudFileInfo* info = nullptr);

struct WriteCloudOptions {
  CloudFormat format = CloudFormat::kAuto;
  bool binary = true;             // PLY binary_little_endian / PCD binary
  Units units = Units::kMetres;   // units written
};

// Writes atomically (temporary file, then rename). Positions are written in
// world coordinates (origin added back) in `units`: float64 for PLY (core's
// PointSetToPly), shortest round-trip decimals for ASCII formats, and for
// PCD float32 (F 4, what PCL's point types read) unless a coordinate exceeds
// 1e4 in magnitude, where float32 would lose millimetres: then float64 (F 8),
// which PCL reads into PCLPointCloud2 but not into its typed PointXYZ...
// structs. Other PCD fields: normal_x normal_y normal_z (F 4), rgb (U 4,
// 0x00RRGGBB, as PCL writes it), intensity (F 4), label (U 4, or I 4 when a
// label is negative).
// XYZ: a "# x y z [nx ny nz] [red green blue] [intensity] [label]" header
// line, then space-separated values (commas for .csv). `binary` is ignored
// for XYZ. An inconsistent PointSet (PointSet::Check) is InvalidArgument.
Status WriteCloud(const std::string& path, const PointSet& points,
                  const WriteCloudOptions& options = {});

// A triangle mesh in metres.
struct Mesh {
  Eigen::Matrix3Xd vertices;
  Eigen::Matrix3Xi triangles;  // vertex indices, counter-clockwise seen from outside
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // as PointSet::origin
  double Area() const;
};

// PLY, OBJ, STL, OFF (Assimp; polygons are triangulated, identical vertices
// joined, every mesh of the scene merged with its node transform). Fails
// with the file name and Assimp's reason; a file with no triangles is an
// error. Vertices beyond 1e4 m get a local origin, as clouds do.
StatusOr<Mesh> ReadMesh(const std::string& path, Units units = Units::kMetres);

// `count` points uniformly distributed over the surface (triangles picked with
// probability proportional to area), each with the face normal (from the
// winding). Same seed, same points (std::mt19937_64). The result has
// mesh.origin as its origin.
PointSet SampleMesh(const Mesh& mesh, size_t count, uint64_t seed = 0);

}  // namespace percept::cloud
