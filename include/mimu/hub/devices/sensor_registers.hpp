// Register addresses and bit fields of the node sensors, from their
// datasheets / register maps: InvenSense MPU-9150 (PS-MPU-9150A, RM-MPU-9150A)
// with its AKM AK8975 magnetometer, TDK InvenSense ICM-20602 (DS-000176) and
// MEMSIC MMC3416xPJ. The drivers and the simulated register maps both use
// these; hub_devices_test pins the values that identify each chip.
#pragma once

#include <cstdint>

namespace mimu::hub::reg {

/// MPU-9150 and ICM-20602 share the InvenSense register layout for what the
/// drivers use.
namespace invensense {
inline constexpr std::uint8_t kSmplrtDiv = 0x19;    // sample rate = internal / (1 + div)
inline constexpr std::uint8_t kConfig = 0x1A;       // bits 2:0 DLPF_CFG; ICM bit 6 FIFO_MODE
inline constexpr std::uint8_t kGyroConfig = 0x1B;   // bits 4:3 FS_SEL; ICM bits 1:0 FCHOICE_B
inline constexpr std::uint8_t kAccelConfig = 0x1C;  // bits 4:3 AFS_SEL
inline constexpr std::uint8_t kAccelConfig2 =
    0x1D;  // ICM only: bits 2:0 A_DLPF_CFG, bit 3 FCHOICE_B
inline constexpr std::uint8_t kFifoEn = 0x23;
inline constexpr std::uint8_t kIntPinCfg = 0x37;  // bit 1 I2C_BYPASS_EN (MPU-9150)
inline constexpr std::uint8_t kIntEnable = 0x38;
inline constexpr std::uint8_t kIntStatus = 0x3A;  // bit 4 FIFO_OFLOW_INT, bit 0 DATA_RDY_INT
inline constexpr std::uint8_t kAccelXoutH =
    0x3B;  // 0x3B..0x40 accel, 0x41..0x42 temp, 0x43..0x48 gyro
inline constexpr std::uint8_t kTempOutH = 0x41;
inline constexpr std::uint8_t kGyroXoutH = 0x43;
inline constexpr std::uint8_t kSignalPathReset = 0x68;
inline constexpr std::uint8_t kUserCtrl =
    0x6A;  // bit 6 FIFO_EN, bit 2 FIFO_RESET, bit 4 I2C_IF_DIS (ICM)
inline constexpr std::uint8_t kPwrMgmt1 = 0x6B;  // bit 7 DEVICE_RESET, bit 6 SLEEP, bits 2:0 CLKSEL
inline constexpr std::uint8_t kPwrMgmt2 = 0x6C;
inline constexpr std::uint8_t kI2cIf = 0x70;  // ICM only: bit 6 I2C_IF_DIS
inline constexpr std::uint8_t kFifoCountH = 0x72;
inline constexpr std::uint8_t kFifoCountL = 0x73;
inline constexpr std::uint8_t kFifoRw = 0x74;
inline constexpr std::uint8_t kWhoAmI = 0x75;

inline constexpr std::uint8_t kDeviceReset = 0x80;
inline constexpr std::uint8_t kSleep = 0x40;
inline constexpr std::uint8_t kClkPll = 0x01;
inline constexpr std::uint8_t kUserFifoEn = 0x40;
inline constexpr std::uint8_t kUserFifoReset = 0x04;
inline constexpr std::uint8_t kIntFifoOverflow = 0x10;
inline constexpr std::uint8_t kIntDataReady = 0x01;
inline constexpr std::uint8_t kBypassEn = 0x02;
inline constexpr std::uint8_t kI2cIfDis = 0x40;
}  // namespace invensense

namespace mpu9150 {
inline constexpr std::uint8_t kI2cAddress = 0x68;  // AD0 low (0x69 with AD0 high)
inline constexpr std::uint8_t kWhoAmIValue = 0x68;
inline constexpr std::size_t kFifoSize = 1024;
// FIFO_EN bits: TEMP 0x80, XG 0x40, YG 0x20, ZG 0x10, ACCEL 0x08.
inline constexpr std::uint8_t kFifoTemp = 0x80;
inline constexpr std::uint8_t kFifoGyro = 0x70;
inline constexpr std::uint8_t kFifoAccel = 0x08;
inline constexpr std::uint8_t kPwrMgmt1Reset = 0x40;  // asleep after reset
}  // namespace mpu9150

namespace icm20602 {
inline constexpr std::uint8_t kWhoAmIValue = 0x12;
inline constexpr std::size_t kFifoSize = 1008;
// FIFO_EN bits: GYRO 0x10, ACCEL 0x08; with either set the chip also writes
// the temperature, so a packet is accel(6) temp(2) gyro(6) = 14 bytes.
inline constexpr std::uint8_t kFifoGyro = 0x10;
inline constexpr std::uint8_t kFifoAccel = 0x08;
inline constexpr std::uint8_t kPwrMgmt1Reset = 0x41;
inline constexpr std::uint8_t kSpiRead = 0x80;  // register address bit 7 on SPI
}  // namespace icm20602

/// AK8975, behind the MPU-9150's auxiliary I2C (pass-through when bypass is on).
namespace ak8975 {
inline constexpr std::uint8_t kI2cAddress = 0x0C;
inline constexpr std::uint8_t kWia = 0x00;  // device id 0x48
inline constexpr std::uint8_t kWiaValue = 0x48;
inline constexpr std::uint8_t kSt1 = 0x02;  // bit 0 DRDY
inline constexpr std::uint8_t kHxl =
    0x03;  // 0x03..0x08: X, Y, Z little-endian, 13-bit two's complement
inline constexpr std::uint8_t kSt2 = 0x09;  // bit 2 DERR, bit 3 HOFL; reading it ends the data read
inline constexpr std::uint8_t kCntl = 0x0A;  // mode
inline constexpr std::uint8_t kAsax = 0x10;  // 0x10..0x12 sensitivity adjustment (fuse ROM)
inline constexpr std::uint8_t kModePowerDown = 0x00;
inline constexpr std::uint8_t kModeSingle = 0x01;
inline constexpr std::uint8_t kModeFuseRom = 0x0F;
inline constexpr std::uint8_t kDrdy = 0x01;
inline constexpr std::uint8_t kHofl = 0x08;
inline constexpr double kMicroteslaPerLsb = 0.3;
inline constexpr double kMaxRateHz = 100.0;  // a single measurement takes up to 9 ms
}  // namespace ak8975

namespace mmc3416 {
inline constexpr std::uint8_t kI2cAddress = 0x30;
inline constexpr std::uint8_t kXoutL =
    0x00;  // 0x00..0x05: X, Y, Z little-endian, unsigned, offset binary
inline constexpr std::uint8_t kStatus = 0x06;  // bit 0 MEAS_DONE, bit 1 PUMP_ON
inline constexpr std::uint8_t kCtrl0 =
    0x07;  // bit 0 TM, bit 1 CONT_MODE, bit 5 SET, bit 6 RESET, bit 7 REFILL_CAP
inline constexpr std::uint8_t kCtrl1 =
    0x08;  // bits 1:0 BW (resolution/measurement time), bit 7 SW_RST
inline constexpr std::uint8_t kProductId = 0x20;
inline constexpr std::uint8_t kProductIdValue = 0x06;
inline constexpr std::uint8_t kTm = 0x01;
inline constexpr std::uint8_t kSet = 0x20;
inline constexpr std::uint8_t kReset = 0x40;
inline constexpr std::uint8_t kRefill = 0x80;
inline constexpr std::uint8_t kSwReset = 0x80;
inline constexpr std::uint8_t kMeasDone = 0x01;
/// BW modes: bits, counts per gauss, measurement time.
struct Mode {
  int bits;
  double counts_per_gauss;
  double time_s;
};
inline constexpr Mode kModes[4] = {
    {16, 2048.0, 7.92e-3}, {16, 2048.0, 4.08e-3}, {14, 512.0, 2.16e-3}, {12, 128.0, 1.20e-3}};
inline constexpr double kRangeGauss = 16.0;
}  // namespace mmc3416

}  // namespace mimu::hub::reg
