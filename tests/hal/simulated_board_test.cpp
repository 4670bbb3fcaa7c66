// SimulatedBoard assembly: the thesis wiring, simulation time relative to construction,
// fault windows from the FaultSpec list, hand-set faults left alone, wiring validation.
#include <gtest/gtest.h>

#include <cerrno>
#include <stdexcept>

#include "hal/clock.hpp"
#include "hal/i2c_bus.hpp"
#include "hal/sim/simulated_board.hpp"
#include "tests/hal/test_signal_source.hpp"

namespace imu::hal::sim {
namespace {

// The mux control register is written with a single byte (a second byte would replace it).
std::error_code select_mask(SimulatedBoard& board, std::uint8_t mask) {
  I2cMessage m{0x70, false, &mask, 1};
  return board.bus().transfer(std::span<I2cMessage>(&m, 1));
}

std::error_code who_am_i(SimulatedBoard& board, int channel, std::uint8_t& value) {
  if (const std::error_code ec = select_mask(board, static_cast<std::uint8_t>(1U << channel))) return ec;
  return read_register(board.bus(), 0x68, 0x75, value);
}

TEST(SimulatedBoard, ThesisWiringPutsFourMpu9250sOnChannels2457) {
  ManualClock clock;
  test::TestSource source;
  SimulatedBoard board(thesis_board_wiring(), source, clock);
  ASSERT_EQ(board.sensor_count(), 4);
  ASSERT_NE(board.mux(), nullptr);
  EXPECT_EQ(board.mux()->address(), 0x70);
  const int channels[4] = {2, 4, 5, 7};
  for (int k = 0; k < 4; ++k) {
    EXPECT_EQ(board.wiring(k).mux_channel, channels[k]);
    EXPECT_EQ(board.sensor(k).options().sensor_index, k);
    std::uint8_t v = 0;
    ASSERT_FALSE(who_am_i(board, channels[k], v)) << k;
    EXPECT_EQ(v, 0x71);
  }
  for (int ch : {0, 1, 3, 6}) {
    std::uint8_t v = 0;
    EXPECT_EQ(who_am_i(board, ch, v).value(), ENXIO) << ch;
  }
  EXPECT_DOUBLE_EQ(board.simulated_bus().bus_speed_hz(), kFastModeHz);
}

TEST(SimulatedBoard, SimulationTimeStartsAtConstruction) {
  ManualClock clock(1000.0);
  test::TestSource source;
  SimulatedBoard board(thesis_board_wiring(), source, clock);
  ASSERT_FALSE(select_mask(board, 0x04));
  ASSERT_FALSE(write_register(board.bus(), 0x68, 0x6B, 0x01));  // wake sensor 0
  clock.advance(0.0503);
  std::uint8_t raw[14];
  ASSERT_FALSE(read_registers(board.bus(), 0x68, 0x3B, raw));
  // Reset defaults (DLPF_CFG 0, FCHOICE_B 0) run the gyro at 8 kHz: the last tick before
  // 50.3 ms on a grid starting at the wake (sim time 0) is 402 / 8000 s.
  EXPECT_NEAR(source.last_t_s[0], 402.0 / 8000.0, 1e-9);
  EXPECT_NEAR(board.sim_time_s(), 0.0503, 1e-12);
}

TEST(SimulatedBoard, AppliesRegisterLevelFaultsByTimeWindow) {
  ManualClock clock;
  test::TestSource source;
  SimulatedBoard board(thesis_board_wiring(), source, clock, kFastModeHz,
                       {FaultSpec{1, FaultKind::disconnect, 0.1, 0.3}, FaultSpec{-1, FaultKind::stuck, 0.2, 0.25},
                        FaultSpec{3, FaultKind::bus_errors, 0.4, 0.5, 0.0},
                        FaultSpec{0, FaultKind::spikes, 0.0, 1.0}});  // physics' business
  std::uint8_t v = 0;
  clock.set(0.05);
  EXPECT_FALSE(who_am_i(board, 4, v));
  clock.set(0.15);
  EXPECT_EQ(who_am_i(board, 4, v).value(), ENXIO);
  EXPECT_FALSE(who_am_i(board, 2, v));
  clock.set(0.22);
  EXPECT_FALSE(who_am_i(board, 5, v));  // a transfer applies the faults of its time
  for (int k = 0; k < 4; ++k) EXPECT_TRUE(board.sensor(k).faults().frozen) << k;
  clock.set(0.35);
  EXPECT_FALSE(who_am_i(board, 4, v));
  EXPECT_FALSE(board.sensor(2).faults().frozen);
  clock.set(0.45);
  EXPECT_FALSE(who_am_i(board, 2, v));
  EXPECT_DOUBLE_EQ(board.sensor(3).faults().bus_error_rate, 0.05);  // magnitude 0: the default
  clock.set(0.55);
  EXPECT_FALSE(who_am_i(board, 2, v));
  EXPECT_DOUBLE_EQ(board.sensor(3).faults().bus_error_rate, 0.0);
  EXPECT_FALSE(board.sensor(0).faults().disconnected);
}

TEST(SimulatedBoard, HandSetFaultsOfUnlistedSensorsStay) {
  ManualClock clock;
  test::TestSource source;
  SimulatedBoard board(thesis_board_wiring(), source, clock, kFastModeHz,
                       {FaultSpec{1, FaultKind::disconnect, 10.0, 20.0}});
  board.sensor(2).faults().disconnected = true;
  std::uint8_t v = 0;
  EXPECT_EQ(who_am_i(board, 5, v).value(), ENXIO);
  EXPECT_TRUE(board.sensor(2).faults().disconnected);
  board.set_faults({});
  board.sensor(1).faults().disconnected = true;  // now unmanaged: stays
  EXPECT_EQ(who_am_i(board, 4, v).value(), ENXIO);
}

TEST(SimulatedBoard, MixedChipsAndPerInstanceFuseRom) {
  ManualClock clock;
  test::TestSource source;
  SimulatedBoard board({{"a", 0, 0x68, 0x73, {1, 2, 3}}, {"b", 1, 0x69, 0x70}}, source, clock);
  std::uint8_t v = 0;
  ASSERT_FALSE(select_mask(board, 0x02));
  ASSERT_FALSE(read_register(board.bus(), 0x69, 0x75, v));
  EXPECT_EQ(v, 0x70);
  EXPECT_EQ(board.sensor(1).magnetometer(), nullptr);
  ASSERT_NE(board.sensor(0).magnetometer(), nullptr);
  EXPECT_NEAR(board.sensor(0).magnetometer()->sensitivity_adjustment(2), (3 - 128) / 256.0 + 1.0, 1e-12);
}

TEST(SimulatedBoard, RefusesImpossibleWiring) {
  ManualClock clock;
  test::TestSource source;
  EXPECT_THROW(SimulatedBoard({{"a", 8, 0x68}}, source, clock), std::invalid_argument);
  SimulatedBoardOptions no_mux;
  no_mux.has_mux = false;
  EXPECT_THROW(SimulatedBoard({{"a", 2, 0x68}}, source, clock, kFastModeHz, {}, no_mux), std::invalid_argument);
  EXPECT_NO_THROW(SimulatedBoard({{"a", -1, 0x68}}, source, clock, kFastModeHz, {}, no_mux));
}

}  // namespace
}  // namespace imu::hal::sim
