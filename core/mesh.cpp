#include "core/mesh.hpp"

#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <string_view>
#include <unordered_map>

#include "core/error.hpp"
#include "core/text_util.hpp"

namespace fiore {

Eigen::Vector3d TriangleMesh::boundsMin() const {
  if (vertices.empty()) return Eigen::Vector3d::Zero();
  Eigen::Vector3d lo = vertices.front();
  for (const auto& v : vertices)
    lo = lo.cwiseMin(v);
  return lo;
}

Eigen::Vector3d TriangleMesh::boundsMax() const {
  if (vertices.empty()) return Eigen::Vector3d::Zero();
  Eigen::Vector3d hi = vertices.front();
  for (const auto& v : vertices)
    hi = hi.cwiseMax(v);
  return hi;
}

namespace {

std::string lineElement(std::size_t line) {
  return "line " + std::to_string(line);
}

// Calls fn(lineNumber, lineText) for every line, CR stripped.
template <typename Fn>
void forEachLine(std::string_view text, Fn&& fn) {
  std::size_t lineNo = 0;
  std::size_t pos = 0;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    fn(++lineNo, line);
    pos = end + 1;
  }
}

Eigen::Vector3d parseVec3(const std::string& path, std::size_t line,
                          const std::vector<std::string_view>& tok, std::size_t first) {
  if (tok.size() < first + 3) {
    throw Error(ErrorCode::kParseError, path, lineElement(line),
                "expected three coordinates, got " + std::to_string(tok.size() - first));
  }
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    const auto d = detail::parseDouble(tok[first + i]);
    if (!d || !std::isfinite(*d)) {
      throw Error(ErrorCode::kParseError, path, lineElement(line),
                  "bad coordinate '" + std::string(tok[first + i]) + "'");
    }
    v[i] = *d;
  }
  return v;
}

TriangleMesh parseObj(const std::string& path, std::string_view text) {
  TriangleMesh mesh;
  // Positive indices may refer to vertices defined later, so ranges are checked at the end;
  // faceLine remembers where each triangle came from for the message.
  std::vector<std::size_t> faceLine;
  std::vector<long long> corners;
  forEachLine(text, [&](std::size_t lineNo, std::string_view line) {
    const auto tok = detail::splitBlanks(line);
    if (tok.empty()) return;
    if (tok[0] == "v") {
      mesh.vertices.push_back(parseVec3(path, lineNo, tok, 1));
    } else if (tok[0] == "f") {
      corners.clear();
      for (std::size_t i = 1; i < tok.size(); ++i) {
        // "i", "i/j", "i//k", "i/j/k": only the position index matters here.
        const std::string_view ref = tok[i].substr(0, tok[i].find('/'));
        long long idx = 0;
        const auto [end, ec] = std::from_chars(ref.data(), ref.data() + ref.size(), idx);
        if (ec != std::errc() || end != ref.data() + ref.size() || idx == 0) {
          throw Error(ErrorCode::kParseError, path, lineElement(lineNo),
                      "bad face vertex '" + std::string(tok[i]) + "'");
        }
        // Negative indices count back from the last vertex defined so far.
        if (idx < 0) idx += static_cast<long long>(mesh.vertices.size()) + 1;
        if (idx <= 0) {
          throw Error(ErrorCode::kParseError, path, lineElement(lineNo),
                      "face vertex '" + std::string(tok[i]) + "' refers before the first vertex");
        }
        corners.push_back(idx - 1);
      }
      if (corners.size() < 3) {
        throw Error(ErrorCode::kParseError, path, lineElement(lineNo),
                    "a face needs at least three vertices, got " + std::to_string(corners.size()));
      }
      for (std::size_t i = 1; i + 1 < corners.size(); ++i) {  // fan triangulation
        mesh.triangles.push_back({static_cast<std::uint32_t>(corners[0]),
                                  static_cast<std::uint32_t>(corners[i]),
                                  static_cast<std::uint32_t>(corners[i + 1])});
        faceLine.push_back(lineNo);
        for (long long c : {corners[0], corners[i], corners[i + 1]}) {
          if (c >= static_cast<long long>(UINT32_MAX)) {
            throw Error(ErrorCode::kParseError, path, lineElement(lineNo),
                        "vertex index too large");
          }
        }
      }
    }
    // Everything else (vn, vt, o, g, s, usemtl, mtllib, l, p, comments) carries no geometry.
  });
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    for (std::uint32_t c : mesh.triangles[t]) {
      if (c >= mesh.vertices.size()) {
        throw Error(ErrorCode::kParseError, path, lineElement(faceLine[t]),
                    "face vertex index " + std::to_string(c + 1) + " out of range (" +
                        std::to_string(mesh.vertices.size()) + " vertices)");
      }
    }
  }
  return mesh;
}

// STL stores each triangle's corners separately; welding bit-identical corners gives a shared
// vertex list that collision libraries and convex hulls handle much better.
class Welder {
 public:
  explicit Welder(TriangleMesh& mesh) : mesh_(mesh) {}
  std::uint32_t add(const Eigen::Vector3d& v) {
    Key key;
    std::memcpy(key.bits, v.data(), sizeof(key.bits));
    auto [it, inserted] =
        index_.try_emplace(key, static_cast<std::uint32_t>(mesh_.vertices.size()));
    if (inserted) mesh_.vertices.push_back(v);
    return it->second;
  }

 private:
  struct Key {
    std::uint64_t bits[3];
    bool operator==(const Key& o) const {
      return bits[0] == o.bits[0] && bits[1] == o.bits[1] && bits[2] == o.bits[2];
    }
  };
  struct KeyHash {
    std::size_t operator()(const Key& k) const {
      std::uint64_t h = 1469598103934665603ull;
      for (std::uint64_t b : k.bits)
        h = (h ^ b) * 1099511628211ull;
      return static_cast<std::size_t>(h ^ (h >> 29));
    }
  };
  TriangleMesh& mesh_;
  std::unordered_map<Key, std::uint32_t, KeyHash> index_;
};

TriangleMesh parseBinaryStl(const std::string& path, const std::string& bytes) {
  static_assert(std::endian::native == std::endian::little, "binary STL reader assumes LE");
  TriangleMesh mesh;
  Welder weld(mesh);
  std::uint32_t n = 0;
  std::memcpy(&n, bytes.data() + 80, 4);
  mesh.triangles.reserve(n);
  for (std::uint32_t f = 0; f < n; ++f) {
    const char* rec = bytes.data() + 84 + 50 * static_cast<std::size_t>(f);
    std::array<std::uint32_t, 3> tri{};
    for (int c = 0; c < 3; ++c) {
      float xyz[3];
      std::memcpy(xyz, rec + 12 + 12 * c, sizeof(xyz));  // skip the 12-byte normal
      const Eigen::Vector3d v(xyz[0], xyz[1], xyz[2]);
      if (!v.allFinite()) {
        throw Error(ErrorCode::kParseError, path, "facet " + std::to_string(f),
                    "non-finite vertex coordinate");
      }
      tri[c] = weld.add(v);
    }
    mesh.triangles.push_back(tri);
  }
  return mesh;
}

TriangleMesh parseAsciiStl(const std::string& path, std::string_view text) {
  TriangleMesh mesh;
  Welder weld(mesh);
  bool sawSolid = false;
  bool inLoop = false;
  std::size_t loopLine = 0;
  std::vector<std::uint32_t> loop;
  forEachLine(text, [&](std::size_t lineNo, std::string_view line) {
    const auto tok = detail::splitBlanks(line);
    if (tok.empty()) return;
    if (!sawSolid) {
      if (tok[0] != "solid") {
        throw Error(ErrorCode::kParseError, path, lineElement(lineNo),
                    "not a binary STL (size is not 84 + 50 * facet count) and not an ASCII STL "
                    "(does not start with 'solid')");
      }
      sawSolid = true;
      return;
    }
    if (tok[0] == "outer") {
      if (inLoop) {
        throw Error(ErrorCode::kParseError, path, lineElement(lineNo), "nested 'outer loop'");
      }
      inLoop = true;
      loopLine = lineNo;
      loop.clear();
    } else if (tok[0] == "vertex") {
      if (!inLoop) {
        throw Error(ErrorCode::kParseError, path, lineElement(lineNo),
                    "'vertex' outside 'outer loop'");
      }
      loop.push_back(weld.add(parseVec3(path, lineNo, tok, 1)));
    } else if (tok[0] == "endloop") {
      if (!inLoop || loop.size() != 3) {
        throw Error(
            ErrorCode::kParseError, path, lineElement(loopLine),
            "a facet loop needs exactly three vertices, got " + std::to_string(loop.size()));
      }
      mesh.triangles.push_back({loop[0], loop[1], loop[2]});
      inLoop = false;
    } else if (tok[0] == "facet" || tok[0] == "endfacet" || tok[0] == "endsolid" ||
               tok[0] == "solid") {
      // Normals are recomputed by whoever needs them; several solids may follow each other.
    } else {
      throw Error(ErrorCode::kParseError, path, lineElement(lineNo),
                  "unexpected keyword '" + std::string(tok[0]) + "'");
    }
  });
  if (inLoop) {
    throw Error(ErrorCode::kParseError, path, lineElement(loopLine), "unterminated 'outer loop'");
  }
  return mesh;
}

}  // namespace

std::shared_ptr<const TriangleMesh> loadMesh(const std::string& path,
                                             const Eigen::Vector3d& scale) {
  const std::string ext = detail::lowerExtension(path);
  if (ext != "obj" && ext != "stl") {
    throw Error(ErrorCode::kUnknownMesh, path, "mesh",
                "unsupported mesh format '" + ext + "' (supported: .obj, .stl)");
  }
  if (!scale.allFinite() || (scale.array() == 0.0).any()) {
    throw Error(ErrorCode::kInvalidArgument, path, "mesh scale",
                "every scale factor must be finite and non-zero");
  }
  const auto bytes = detail::readFileBytes(path);
  if (!bytes) throw Error(ErrorCode::kUnknownMesh, path, "mesh", "file not found or unreadable");

  TriangleMesh mesh;
  if (ext == "obj") {
    mesh = parseObj(path, *bytes);
  } else {
    bool binary = false;
    if (bytes->size() >= 84) {
      std::uint32_t n = 0;
      std::memcpy(&n, bytes->data() + 80, 4);
      binary = bytes->size() == 84 + 50 * static_cast<std::uint64_t>(n);
    }
    mesh = binary ? parseBinaryStl(path, *bytes) : parseAsciiStl(path, *bytes);
  }
  if (mesh.triangles.empty()) {
    throw Error(ErrorCode::kUnknownMesh, path, "mesh", "the file holds no triangles");
  }
  for (auto& v : mesh.vertices)
    v = v.cwiseProduct(scale);
  // A mirroring scale turns the winding inside out; swap two corners to keep it outward.
  if (scale.prod() < 0.0) {
    for (auto& t : mesh.triangles)
      std::swap(t[1], t[2]);
  }
  mesh.sourcePath = path;
  return std::make_shared<const TriangleMesh>(std::move(mesh));
}

void writeObj(const TriangleMesh& mesh, const std::string& path) {
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    for (std::uint32_t c : mesh.triangles[t]) {
      if (c >= mesh.vertices.size()) {
        throw Error(ErrorCode::kInvalidArgument, path, "triangle " + std::to_string(t),
                    "vertex index " + std::to_string(c) + " out of range");
      }
    }
  }
  std::string out = "# written by fiore\n";
  out.reserve(out.size() + mesh.vertices.size() * 40 + mesh.triangles.size() * 24);
  for (const auto& v : mesh.vertices) {
    out += "v " + detail::formatDouble(v.x()) + ' ' + detail::formatDouble(v.y()) + ' ' +
           detail::formatDouble(v.z()) + '\n';
  }
  for (const auto& t : mesh.triangles) {
    out += "f " + std::to_string(t[0] + 1) + ' ' + std::to_string(t[1] + 1) + ' ' +
           std::to_string(t[2] + 1) + '\n';
  }
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) throw Error(ErrorCode::kFileNotFound, path, "mesh", "cannot open for writing");
  file.write(out.data(), static_cast<std::streamsize>(out.size()));
  if (!file) throw Error(ErrorCode::kFileNotFound, path, "mesh", "write failed");
}

}  // namespace fiore
