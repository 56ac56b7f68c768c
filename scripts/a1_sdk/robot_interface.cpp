// Python module robot_interface for unitree_legged_sdk v3.3.1 (the Unitree A1's low-level interface),
// built by scripts/build_a1_sdk.sh against the SDK's headers, with comm.h's C arrays as std::array
// (the same packed layout) so that pybind11 can bind them.
//
// Bound: LeggedType, HighLevelType, the constants LOWLEVEL, HIGHLEVEL, PosStopF, VelStopF and the low-level
// datagram lengths, IMU, LED, MotorState, MotorCmd, LowState, LowCmd, UDP and Safety. UDP has v3.3.1's two
// client constructors, UDP(level) (192.168.123.10:8007 from port 8080) and UDP(localPort, targetIP,
// targetPort, sendLength, recvLength), and UDP(level, localPort, targetIP, targetPort), the latter with the
// low-level datagram lengths. Elements of the struct arrays of structs (motorCmd, motorState, led) are
// views of the struct's own.

#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstring>
#include <string>

#include "unitree_legged_sdk/unitree_legged_sdk.h"

namespace py = pybind11;
using namespace UNITREE_LEGGED_SDK;

// The packed sizes of comm.h: the patch to std::array must not move a field.
static_assert(sizeof(MotorState) == 38, "MotorState layout");
static_assert(sizeof(MotorCmd) == 33, "MotorCmd layout");
static_assert(sizeof(IMU) == 53, "IMU layout");
static_assert(sizeof(LowState) == 891, "LowState layout");
static_assert(sizeof(LowCmd) == 730, "LowCmd layout");

// v3.3.1's low-level datagrams on the wire [bytes] (the library packs the structs itself).
constexpr int LOW_CMD_WIRE_LENGTH = 610;
constexpr int LOW_STATE_WIRE_LENGTH = 771;

// The library keeps the target address as a pointer: give it storage that lives as long as the process.
static const char *kept(const std::string &text) { return strdup(text.c_str()); }

PYBIND11_MODULE(robot_interface, m) {
    m.doc() = "unitree_legged_sdk v3.3.1 low-level interface (A1, Aliengo)";
    m.attr("SDK_VERSION") = "v3.3.1";
    m.attr("LOWLEVEL") = LOWLEVEL;
    m.attr("HIGHLEVEL") = HIGHLEVEL;
    m.attr("PosStopF") = PosStopF;
    m.attr("VelStopF") = VelStopF;
    m.attr("LOW_CMD_WIRE_LENGTH") = LOW_CMD_WIRE_LENGTH;
    m.attr("LOW_STATE_WIRE_LENGTH") = LOW_STATE_WIRE_LENGTH;

    py::enum_<LeggedType>(m, "LeggedType").value("Aliengo", LeggedType::Aliengo).value("A1", LeggedType::A1);
    py::enum_<HighLevelType>(m, "HighLevelType").value("Basic", HighLevelType::Basic).value("Sport", HighLevelType::Sport);

    py::class_<IMU>(m, "IMU")
        .def(py::init<>())
        .def_readwrite("quaternion", &IMU::quaternion)
        .def_readwrite("gyroscope", &IMU::gyroscope)
        .def_readwrite("accelerometer", &IMU::accelerometer)
        .def_readwrite("rpy", &IMU::rpy)
        .def_readwrite("temperature", &IMU::temperature);

    py::class_<LED>(m, "LED")
        .def(py::init<>())
        .def_readwrite("r", &LED::r)
        .def_readwrite("g", &LED::g)
        .def_readwrite("b", &LED::b);

    py::class_<MotorState>(m, "MotorState")
        .def(py::init<>())
        .def_readwrite("mode", &MotorState::mode)
        .def_readwrite("q", &MotorState::q)
        .def_readwrite("dq", &MotorState::dq)
        .def_readwrite("ddq", &MotorState::ddq)
        .def_readwrite("tauEst", &MotorState::tauEst)
        .def_readwrite("q_raw", &MotorState::q_raw)
        .def_readwrite("dq_raw", &MotorState::dq_raw)
        .def_readwrite("ddq_raw", &MotorState::ddq_raw)
        .def_readwrite("temperature", &MotorState::temperature)
        .def_readwrite("reserve", &MotorState::reserve);

    py::class_<MotorCmd>(m, "MotorCmd")
        .def(py::init<>())
        .def_readwrite("mode", &MotorCmd::mode)
        .def_readwrite("q", &MotorCmd::q)
        .def_readwrite("dq", &MotorCmd::dq)
        .def_readwrite("tau", &MotorCmd::tau)
        .def_readwrite("Kp", &MotorCmd::Kp)
        .def_readwrite("Kd", &MotorCmd::Kd)
        .def_readwrite("reserve", &MotorCmd::reserve);

    py::class_<LowState>(m, "LowState")
        .def(py::init([]() { LowState s; std::memset(&s, 0, sizeof(s)); return s; }))
        .def_readwrite("levelFlag", &LowState::levelFlag)
        .def_readwrite("commVersion", &LowState::commVersion)
        .def_readwrite("robotID", &LowState::robotID)
        .def_readwrite("SN", &LowState::SN)
        .def_readwrite("bandWidth", &LowState::bandWidth)
        .def_readwrite("imu", &LowState::imu)
        .def_readwrite("motorState", &LowState::motorState)
        .def_readwrite("footForce", &LowState::footForce)
        .def_readwrite("footForceEst", &LowState::footForceEst)
        .def_readwrite("tick", &LowState::tick)
        .def_readwrite("wirelessRemote", &LowState::wirelessRemote)
        .def_readwrite("reserve", &LowState::reserve)
        .def_readwrite("crc", &LowState::crc);

    py::class_<LowCmd>(m, "LowCmd")
        .def(py::init([]() { LowCmd c; std::memset(&c, 0, sizeof(c)); return c; }))
        .def_readwrite("levelFlag", &LowCmd::levelFlag)
        .def_readwrite("commVersion", &LowCmd::commVersion)
        .def_readwrite("robotID", &LowCmd::robotID)
        .def_readwrite("SN", &LowCmd::SN)
        .def_readwrite("bandWidth", &LowCmd::bandWidth)
        .def_readwrite("motorCmd", &LowCmd::motorCmd)
        .def_readwrite("led", &LowCmd::led)
        .def_readwrite("wirelessRemote", &LowCmd::wirelessRemote)
        .def_readwrite("reserve", &LowCmd::reserve)
        .def_readwrite("crc", &LowCmd::crc);

    py::class_<UDP>(m, "UDP")
        .def(py::init<uint8_t>(), py::arg("level"))
        .def(py::init([](uint16_t local_port, const std::string &target_ip, uint16_t target_port, int send_length,
                         int recv_length) {
                 return new UDP(local_port, kept(target_ip), target_port, send_length, recv_length);
             }),
             py::arg("localPort"), py::arg("targetIP"), py::arg("targetPort"), py::arg("sendLength"),
             py::arg("recvLength"))
        .def(py::init([](uint8_t level, uint16_t local_port, const std::string &target_ip, uint16_t target_port) {
                 if (level != LOWLEVEL) throw py::value_error("UDP(level, localPort, targetIP, targetPort): low level only");
                 return new UDP(local_port, kept(target_ip), target_port, LOW_CMD_WIRE_LENGTH, LOW_STATE_WIRE_LENGTH);
             }),
             py::arg("level"), py::arg("localPort"), py::arg("targetIP"), py::arg("targetPort"))
        .def("InitCmdData", py::overload_cast<LowCmd &>(&UDP::InitCmdData))
        .def("SetSend", py::overload_cast<LowCmd &>(&UDP::SetSend))
        .def("GetRecv", py::overload_cast<LowState &>(&UDP::GetRecv))
        .def("Send", &UDP::Send, py::call_guard<py::gil_scoped_release>())
        .def("Recv", &UDP::Recv, py::call_guard<py::gil_scoped_release>());

    py::class_<Safety>(m, "Safety")
        .def(py::init<LeggedType>())
        .def("PositionLimit", &Safety::PositionLimit)
        .def("PowerProtect", &Safety::PowerProtect)
        .def("PositionProtect", &Safety::PositionProtect, py::arg("cmd"), py::arg("state"), py::arg("limit") = 0.087);
}
