#include "mimu/body/bvh.hpp"

#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <numbers>
#include <sstream>

#include "mimu/math/euler.hpp"
#include "mimu/math/units.hpp"

namespace mimu::body {
namespace {

using File = std::unique_ptr<std::FILE, int (*)(std::FILE*)>;

void write_joint(std::FILE* f, const BodyModel& m, std::size_t i, int depth) {
  const std::string pad(static_cast<std::size_t>(depth) * 2, ' ');
  const Segment& s = m.segments[i];
  const bool root = s.parent < 0;
  fmt::print(f, "{}{} {}\n{}{{\n", pad, root ? "ROOT" : "JOINT", s.name, pad);
  // The root's OFFSET is zero: its rest position is in the position channels.
  const Eigen::Vector3d o = root ? Eigen::Vector3d::Zero() : s.offset_m;
  fmt::print(f, "{}  OFFSET {:.6f} {:.6f} {:.6f}\n", pad, o.x(), o.y(), o.z());
  if (root)
    fmt::print(f, "{}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n",
               pad);
  else
    fmt::print(f, "{}  CHANNELS 3 Zrotation Xrotation Yrotation\n", pad);
  bool has_child = false;
  for (std::size_t c = 0; c < m.segments.size(); ++c) {
    if (m.segments[c].parent == static_cast<int>(i)) {
      has_child = true;
      write_joint(f, m, c, depth + 1);
    }
  }
  if (!has_child || s.end_m) {
    const Eigen::Vector3d e = s.end_m ? *s.end_m : Eigen::Vector3d(0, -0.1, 0);
    fmt::print(f, "{}  End Site\n{}  {{\n{}    OFFSET {:.6f} {:.6f} {:.6f}\n{}  }}\n", pad, pad,
               pad, e.x(), e.y(), e.z(), pad);
  }
  fmt::print(f, "{}}}\n", pad);
}

// The three ZXY angles (degrees) of a rotation: the channel values.
std::array<double, 3> zxy_deg(const Quatd& q) {
  const auto e = math::euler_zxy_from_quat<double>(q);
  return {e.yaw * math::kDegPerRad, e.pitch * math::kDegPerRad, e.roll * math::kDegPerRad};
}

Quatd axis_quat(char axis, double deg) {
  const double h = 0.5 * deg / math::kDegPerRad;
  Quatd q(std::cos(h), 0, 0, 0);
  q[1 + (axis - 'X')] = std::sin(h);
  return q;
}

}  // namespace

Quatd bvh_world_from_enu() {
  math::Mat3<double> a;
  a << 1, 0, 0,  // X = East
      0, 0, 1,   // Y = Up
      0, -1, 0;  // Z = South
  return math::quat_from_rotation_matrix<double>(a);
}

void write_bvh(const std::string& path, const BodyModel& model, const SegmentOrientationTable& seg,
               int decimate) {
  if (decimate < 1) throw BodyError("write_bvh: decimate must be at least 1");
  if (seg.quats.size() != model.segments.size())
    throw BodyError(fmt::format("write_bvh: {} segment series for the {} segments of '{}'",
                                seg.quats.size(), model.segments.size(), model.name));
  if (!(seg.rate_hz > 0)) throw BodyError("write_bvh: the rate must be positive");
  const File f(std::fopen(path.c_str(), "wb"), &std::fclose);
  if (!f) throw BodyError(fmt::format("{}: cannot write the BVH file", path));
  fmt::print(f.get(), "HIERARCHY\n");
  write_joint(f.get(), model, 0, 0);
  const std::size_t step = static_cast<std::size_t>(decimate);
  const std::size_t frames = (seg.size() + step - 1) / step;
  fmt::print(f.get(), "MOTION\nFrames: {}\nFrame Time: {:.9f}\n", frames,
             static_cast<double>(decimate) / seg.rate_hz);
  const Quatd world = bvh_world_from_enu();
  const Eigen::Vector3d& p = model.segments[0].offset_m;
  // Joints in file order: the depth-first order write_joint uses.
  std::vector<std::size_t> order;
  std::vector<std::size_t> stack = {0};
  while (!stack.empty()) {
    const std::size_t i = stack.back();
    stack.pop_back();
    order.push_back(i);
    for (std::size_t c = model.segments.size(); c-- > 0;)
      if (model.segments[c].parent == static_cast<int>(i)) stack.push_back(c);
  }
  for (std::size_t k = 0; k < seg.size(); k += step) {
    std::string line = fmt::format("{:.6f} {:.6f} {:.6f}", p.x(), p.y(), p.z());
    for (std::size_t i : order) {
      const Segment& s = model.segments[i];
      const Quatd q =
          s.parent < 0
              ? math::quat_multiply<double>(world, seg.quats[i][k])
              : math::quat_multiply<double>(
                    math::quat_conjugate<double>(seg.quats[static_cast<std::size_t>(s.parent)][k]),
                    seg.quats[i][k]);
      const auto a = zxy_deg(q);
      line += fmt::format(" {:.6f} {:.6f} {:.6f}", a[0], a[1], a[2]);
    }
    fmt::print(f.get(), "{}\n", line);
  }
  if (std::ferror(f.get()) != 0) throw BodyError(fmt::format("{}: write failed", path));
}

std::size_t BvhFile::channel_count() const {
  std::size_t n = 0;
  for (const auto& j : joints) n += j.channels.size();
  return n;
}

std::vector<Quatd> BvhFile::world_rotations(std::size_t f) const {
  std::vector<Quatd> out(joints.size());
  std::size_t col = 0;
  for (std::size_t i = 0; i < joints.size(); ++i) {
    Quatd local(1, 0, 0, 0);
    for (const auto& ch : joints[i].channels) {
      const double v = frames[f][col++];
      if (ch.size() == 9 && ch.substr(1) == "rotation")
        local = math::quat_multiply<double>(local, axis_quat(ch[0], v));
    }
    out[i] = joints[i].parent < 0 ? local
                                  : math::quat_multiply<double>(
                                        out[static_cast<std::size_t>(joints[i].parent)], local);
  }
  return out;
}

BvhFile read_bvh(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw BodyError(fmt::format("{}: cannot open the BVH file", path));
  BvhFile b;
  std::string line;
  int line_no = 0;
  auto fail = [&](const std::string& what) {
    throw BodyError(fmt::format("{}:{}: {}", path, line_no, what));
  };
  auto next = [&](std::istringstream& ss) {
    for (;;) {
      if (!std::getline(in, line)) fail("unexpected end of file");
      ++line_no;
      ss = std::istringstream(line);
      std::string probe;
      if (ss >> probe) {
        ss = std::istringstream(line);
        return;
      }
    }
  };
  std::istringstream ss;
  next(ss);
  std::string word;
  ss >> word;
  if (word != "HIERARCHY") fail("expected HIERARCHY");
  std::vector<int> stack;  // open joints; -2 marks an End Site
  bool in_end_site = false;
  for (;;) {
    next(ss);
    ss >> word;
    if (word == "ROOT" || word == "JOINT") {
      if ((word == "ROOT") != stack.empty()) fail(word + " where it cannot be");
      BvhJoint j;
      if (!(ss >> j.name)) fail("joint without a name");
      j.parent = stack.empty() ? -1 : stack.back();
      b.joints.push_back(j);
      next(ss);
      ss >> word;
      if (word != "{") fail("expected '{'");
      stack.push_back(static_cast<int>(b.joints.size()) - 1);
    } else if (word == "End") {
      ss >> word;
      if (word != "Site" || stack.empty()) fail("expected End Site inside a joint");
      next(ss);
      ss >> word;
      if (word != "{") fail("expected '{'");
      in_end_site = true;
    } else if (word == "OFFSET") {
      Eigen::Vector3d o;
      if (!(ss >> o.x() >> o.y() >> o.z())) fail("OFFSET needs 3 numbers");
      if (stack.empty()) fail("OFFSET outside a joint");
      BvhJoint& j = b.joints[static_cast<std::size_t>(stack.back())];
      if (in_end_site) {
        j.has_end_site = true;
        j.end_site = o;
      } else {
        j.offset = o;
      }
    } else if (word == "CHANNELS") {
      std::size_t n = 0;
      if (!(ss >> n) || n > 6 || stack.empty() || in_end_site) fail("bad CHANNELS line");
      BvhJoint& j = b.joints[static_cast<std::size_t>(stack.back())];
      for (std::size_t c = 0; c < n; ++c) {
        if (!(ss >> word)) fail(fmt::format("CHANNELS {} lists fewer channels", n));
        static const char* kKnown[] = {"Xposition", "Yposition", "Zposition",
                                       "Xrotation", "Yrotation", "Zrotation"};
        bool known = false;
        for (const char* k : kKnown) known = known || word == k;
        if (!known) fail(fmt::format("unknown channel '{}'", word));
        j.channels.push_back(word);
      }
    } else if (word == "}") {
      if (in_end_site) {
        in_end_site = false;
      } else {
        if (stack.empty()) fail("unbalanced '}'");
        stack.pop_back();
      }
    } else if (word == "MOTION") {
      if (!stack.empty() || in_end_site) fail("MOTION before the hierarchy is closed");
      break;
    } else {
      fail(fmt::format("unexpected '{}'", word));
    }
  }
  if (b.joints.empty()) fail("no joints");
  next(ss);
  ss >> word;
  if (word != "Frames:" || !(ss >> b.frame_count)) fail("expected 'Frames: <count>'");
  next(ss);
  std::string time_word;
  ss >> word >> time_word;
  if (word != "Frame" || time_word != "Time:" || !(ss >> b.frame_time_s) || !(b.frame_time_s > 0))
    fail("expected 'Frame Time: <seconds>'");
  const std::size_t channels = b.channel_count();
  while (std::getline(in, line)) {
    ++line_no;
    std::istringstream row(line);
    std::vector<double> v;
    double x = 0;
    while (row >> x) v.push_back(x);
    if (!row.eof()) fail("a frame value is not a number");
    if (v.empty()) continue;
    if (v.size() != channels)
      fail(fmt::format("frame {} has {} values; the hierarchy has {} channels", b.frames.size(),
                       v.size(), channels));
    b.frames.push_back(std::move(v));
  }
  if (b.frames.size() != b.frame_count)
    fail(fmt::format("'Frames: {}' but {} frames follow", b.frame_count, b.frames.size()));
  return b;
}

}  // namespace mimu::body
