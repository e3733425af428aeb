// Recordings and estimates as small classes with numpy properties, and the
// readers and writers of mimu::io (BROAD HDF5, CSV, OpenSense .sto).
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include "bindings.hpp"
#include "mimu/io/opensense.hpp"
#include "mimu/io/readers.hpp"
#include "mimu/io/recording_writer.hpp"
#include "mimu/io/writers.hpp"
#include "numpy_util.hpp"

namespace mimu::py {

namespace {

std::vector<Eigen::Vector3d> optional_rows3(const pyb::object& a, const char* name, std::size_t n) {
  if (a.is_none()) return std::vector<Eigen::Vector3d>(n, Eigen::Vector3d::Constant(std::nan("")));
  return rows_from<3>(DoubleArray(a), name, static_cast<pyb::ssize_t>(n));
}

io::Recording make_recording(const DoubleArray& gyr, const DoubleArray& acc, const pyb::object& mag,
                             const pyb::object& time, double sampling_rate_hz,
                             const pyb::object& ref_quat, const pyb::object& movement,
                             const std::string& info) {
  io::Recording r;
  r.gyr = rows_from<3>(gyr, "gyr");
  const std::size_t n = r.gyr.size();
  const auto rows = static_cast<pyb::ssize_t>(n);
  r.acc = rows_from<3>(acc, "acc", rows);
  r.mag = optional_rows3(mag, "mag", n);
  if (!ref_quat.is_none()) r.ref_quat = rows_from<4>(DoubleArray(ref_quat), "ref_quat", rows);
  if (!movement.is_none()) {
    const auto mv = pyb::array_t<std::uint8_t, pyb::array::forcecast>(movement);
    if (mv.ndim() != 1 || mv.shape(0) != rows)
      throw pyb::value_error("movement: expected " + std::to_string(n) + " values");
    r.movement.assign(mv.data(), mv.data() + n);
  }
  if (!time.is_none()) {
    r.time_ns = times_ns_from(pyb::array(time), "time");
    if (r.time_ns.size() != n)
      throw pyb::value_error("time: expected " + std::to_string(n) + " values");
    if (sampling_rate_hz <= 0 && n > 1)
      sampling_rate_hz = 1e9 * static_cast<double>(n - 1) /
                         static_cast<double>(r.time_ns.back() - r.time_ns.front());
  } else {
    if (!(sampling_rate_hz > 0)) throw pyb::value_error("give time or a sampling_rate_hz > 0");
    for (std::size_t i = 0; i < n; ++i)
      r.time_ns.push_back(std::llround(static_cast<double>(i) * 1e9 / sampling_rate_hz));
  }
  r.sampling_rate_hz = sampling_rate_hz;
  r.info = info;
  return r;
}

DoubleArray time_s(const std::vector<std::int64_t>& ns) {
  DoubleArray out(static_cast<pyb::ssize_t>(ns.size()));
  for (std::size_t i = 0; i < ns.size(); ++i)
    out.mutable_data()[i] = static_cast<double>(ns[i]) * 1e-9;
  return out;
}

}  // namespace

void bind_io(pyb::module_& m) {
  pyb::class_<io::Recording>(m, "Recording", R"doc(
One node's recording: gyr (rad/s), acc (m/s^2), mag (uT; NaN rows: no sample)
as (N, 3) arrays, time_ns (int64), optional ref_quat (N, 4) optical reference
[w, x, y, z] (NaN rows where occluded) and movement (N,) uint8 (1: counts for
error figures). The array properties are read-only views of the recording's
memory (no copy per access; `numpy.array(rec.gyr)` makes a writable copy).

Recording(gyr, acc, mag=None, time=None, sampling_rate_hz=0, ref_quat=None,
movement=None, info=""): time is seconds (float) or nanoseconds (int64);
without it, sampling_rate_hz sets an even time base from 0.
)doc")
      .def(pyb::init(&make_recording), pyb::arg("gyr"), pyb::arg("acc"),
           pyb::arg("mag") = pyb::none(), pyb::arg("time") = pyb::none(),
           pyb::arg("sampling_rate_hz") = 0.0, pyb::arg("ref_quat") = pyb::none(),
           pyb::arg("movement") = pyb::none(), pyb::arg("info") = "")
      .def_readonly("source", &io::Recording::source, "The file it was read from.")
      .def_readonly("info", &io::Recording::info, "Free text (BROAD's info attribute).")
      .def_readonly("sampling_rate_hz", &io::Recording::sampling_rate_hz, "Nominal rate, Hz.")
      .def_property_readonly(
          "time_ns",
          [](const pyb::object& self) {
            return view_of(self.cast<const io::Recording&>().time_ns, self);
          },
          "Timestamps, int64 ns.")
      .def_property_readonly(
          "time_s", [](const io::Recording& r) { return time_s(r.time_ns); },
          "Timestamps, s (float64).")
      .def_property_readonly(
          "gyr",
          [](const pyb::object& self) {
            return view_of<3>(self.cast<const io::Recording&>().gyr, self);
          },
          "Gyroscope (N, 3), rad/s.")
      .def_property_readonly(
          "acc",
          [](const pyb::object& self) {
            return view_of<3>(self.cast<const io::Recording&>().acc, self);
          },
          "Accelerometer (N, 3), m/s^2.")
      .def_property_readonly(
          "mag",
          [](const pyb::object& self) {
            return view_of<3>(self.cast<const io::Recording&>().mag, self);
          },
          "Magnetometer (N, 3), uT; NaN rows: no sample.")
      .def_property_readonly(
          "ref_quat",
          [](const pyb::object& self) -> pyb::object {
            const auto& r = self.cast<const io::Recording&>();
            if (!r.has_reference()) return pyb::none();
            return view_of<4>(r.ref_quat, self);
          },
          "Optical reference (N, 4) [w, x, y, z], or None.")
      .def_property_readonly(
          "movement",
          [](const pyb::object& self) -> pyb::object {
            const auto& r = self.cast<const io::Recording&>();
            if (r.movement.empty()) return pyb::none();
            return view_of(r.movement, self);
          },
          "Movement mask (N,) uint8, or None.")
      .def("__len__", &io::Recording::size)
      .def("__repr__", [](const io::Recording& r) {
        return "<mimu.Recording " + std::to_string(r.size()) + " samples at " +
               std::to_string(r.sampling_rate_hz) + " Hz from '" + r.source + "'>";
      });

  pyb::class_<io::Estimates>(m, "Estimates", R"doc(
Per-sample filter output: time_ns, quat (N, 4) [w, x, y, z] in `frame`,
euler_zxy (N, 3) yaw, pitch, roll in degrees, flags (N,) uint32 (FLAGS bits).

Estimates(time, quat, flags=None, filter="", frame="enu"): for writing
quaternions from elsewhere; time in s (float) or ns (int64).
)doc")
      .def(pyb::init([](const pyb::array& time, const DoubleArray& quat, const pyb::object& flags,
                        const std::string& filter, const std::string& frame) {
             io::Estimates e;
             e.quat = rows_from<4>(quat, "quat");
             e.time_ns = times_ns_from(time, "time");
             if (e.time_ns.size() != e.quat.size())
               throw pyb::value_error("time: expected as many values as quat has rows");
             if (!flags.is_none()) {
               const auto f = pyb::array_t<std::uint32_t, pyb::array::forcecast>(flags);
               if (f.ndim() != 1 || static_cast<std::size_t>(f.shape(0)) != e.quat.size())
                 throw pyb::value_error("flags: expected as many values as quat has rows");
               e.flags.assign(f.data(), f.data() + f.shape(0));
             }
             e.filter = filter;
             e.frame = frame;
             return e;
           }),
           pyb::arg("time"), pyb::arg("quat"), pyb::arg("flags") = pyb::none(),
           pyb::arg("filter") = "", pyb::arg("frame") = "enu")
      .def_readonly("filter", &io::Estimates::filter, "Filter name.")
      .def_readonly("frame", &io::Estimates::frame, "Earth frame of quat (enu, ned, nwu).")
      .def_property_readonly(
          "time_ns", [](const io::Estimates& e) { return vector_array(e.time_ns); },
          "Timestamps, int64 ns.")
      .def_property_readonly(
          "time_s", [](const io::Estimates& e) { return time_s(e.time_ns); }, "Timestamps, s.")
      .def_property_readonly(
          "quat", [](const io::Estimates& e) { return array_from<4>(e.quat); },
          "Quaternions (N, 4), [w, x, y, z].")
      .def_property_readonly(
          "euler_zxy", [](const io::Estimates& e) { return array_from<3>(e.euler_zxy); },
          "ZXY Euler angles (N, 3): yaw, pitch, roll in degrees ((0, 3) when absent).")
      .def_property_readonly(
          "flags", [](const io::Estimates& e) { return vector_array(e.flags); },
          "Per-sample FLAGS bits, uint32.")
      .def("__len__", &io::Estimates::size)
      .def("__repr__", [](const io::Estimates& e) {
        return "<mimu.Estimates " + std::to_string(e.size()) + " samples of '" + e.filter + "'>";
      });

  m.def("read_recording", &io::read_recording, pyb::arg("path"),
        "Reads a recording: BROAD-layout HDF5 (.hdf5/.h5) or CSV (.csv), see docs/formats.md. "
        "Raises IoError naming the file and dataset/line/column.");
  m.def("read_broad_hdf5", &io::read_broad_hdf5, pyb::arg("path"),
        "Reads a BROAD-layout HDF5 recording.");
  m.def("read_csv", &io::read_csv, pyb::arg("path"), "Reads a CSV recording.");
  m.def(
      "write_recording",
      [](const std::string& path, const io::Recording& rec) { io::write_broad_hdf5(path, rec); },
      pyb::arg("path"), pyb::arg("recording"),
      "Writes a recording in the BROAD HDF5 layout (what read_recording reads back).");
  m.def("write_estimates", &io::write_estimates, pyb::arg("path"), pyb::arg("estimates"),
        "Writes estimates as CSV (.csv) or HDF5 (.hdf5/.h5), see docs/formats.md.");

  m.def(
      "write_opensense_sto",
      [](const std::filesystem::path& path, const DoubleArray& time_s, const pyb::dict& quats,
         double rate_hz) {
        io::OrientationTable t;
        t.rate_hz = rate_hz;
        check_shape(time_s, "time_s", 0);
        t.time_s.assign(time_s.data(), time_s.data() + time_s.shape(0));
        for (const auto& [key, value] : quats) {
          t.names.push_back(pyb::str(key));
          t.quats.push_back(rows_from<4>(DoubleArray(pyb::reinterpret_borrow<pyb::object>(value)),
                                         t.names.back().c_str()));
        }
        io::write_opensense_sto(path, t);
      },
      pyb::arg("path"), pyb::arg("time_s"), pyb::arg("quats"), pyb::arg("rate_hz"),
      "Writes an OpenSim OpenSense orientation file: quats maps IMU names (model bodies, e.g. "
      "'pelvis'; '_imu' is appended) to (N, 4) [w, x, y, z] arrays on the time base time_s.");
  m.def(
      "read_opensense_sto",
      [](const std::filesystem::path& path) {
        const auto t = io::read_opensense_sto(path);
        pyb::dict quats;
        for (std::size_t c = 0; c < t.names.size(); ++c)
          quats[pyb::str(t.names[c])] = array_from<4>(t.quats[c]);
        pyb::dict out;
        out["rate_hz"] = t.rate_hz;
        out["time_s"] = vector_array(t.time_s);
        out["quats"] = quats;
        return out;
      },
      pyb::arg("path"),
      "Reads an OpenSense orientation file (strict) into {'rate_hz', 'time_s', 'quats': {name: "
      "(N, 4)}}; names without the _imu suffix. Raises IoError 'file:line: ...'.");
}

}  // namespace mimu::py
