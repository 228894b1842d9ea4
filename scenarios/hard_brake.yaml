name: hard_brake
description: >
  The paper's critical car-following test (section 6.2): the LV starts at 11 m/s, brakes at
  -0.5 m/s^2 from 18 to 25 s (to 7.5 m/s), accelerates at +1 m/s^2 from 50 to 55 s (to 12.5 m/s),
  brakes at -6 m/s^2 from 62 s until it stands still (at 64.08 s) and at -5 m/s^2 from 98 s until
  standstill. Both hard brakes exceed the FV's a_min = -4 m/s^2 on purpose. The paper does not say
  how the LV restarts; here it waits about 6 s at each standstill and then accelerates at +1 m/s^2
  for 11 s back to 11 m/s (from 70 s and from 106 s), like a queue discharging. No signal.
dt: 0.04
duration: 200
signal: null
leader:
  kind: profile
  initial_speed: 11
  initial_position: 0
  segments:
    - {from: 18, to: 25, accel: -0.5}
    - {from: 50, to: 55, accel: 1.0}
    - {from: 62, until_stop: true, accel: -6.0}
    - {from: 70, to: 81, accel: 1.0}
    - {from: 98, until_stop: true, accel: -5.0}
    - {from: 106, to: 117, accel: 1.0}
follower:
  speed: 11
  acceleration: 0
  gap: 25
