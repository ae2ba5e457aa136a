# Pick and place with a six-joint arm (X-series servos, ids 1-6), angles in degrees.
# `tangents: monotone` keeps every segment between its two waypoints' values, so the arm
# never swings past a pose it returns to and the gripper never passes its open and closed
# values. `hold: S` rests at a waypoint for S seconds (t stays the clock time: the next
# waypoint's t leaves room for the hold); `stop: true` passes a waypoint at rest.
rate_hz: 100
units: deg
endpoints: rest
tangents: monotone
joints:
  - name: base
    id: 1
    limits: {min: -150, max: 150, velocity: 90, acceleration: 360}
  - name: shoulder
    id: 2
    limits: {min: -90, max: 90, velocity: 60, acceleration: 240}
  - name: elbow
    id: 3
    limits: {min: -120, max: 120, velocity: 90, acceleration: 360}
  - name: wrist_pitch
    id: 4
    limits: {min: -100, max: 100, velocity: 120, acceleration: 480}
  - name: wrist_roll
    id: 5
    limits: {min: -150, max: 150, velocity: 120, acceleration: 480}
  - name: gripper
    id: 6
    limits: {min: 0, max: 60, velocity: 120, acceleration: 600}
waypoints:
  - {t: 0.0, q: [0, 0, 0, 0, 0, 10]}                          # home, gripper open
  - {t: 2.0, q: [-60, 30, 45, -30, 0, 10]}                    # above the part
  - {t: 3.0, q: [-60, 40, 55, -40, 0, 10], stop: true}        # down onto the part
  - {t: 3.8, q: [-60, 40, 55, -40, 0, 45], hold: 0.4}         # grip, and let it settle
  - {t: 5.2, q: [-60, 25, 40, -25, 0, 45]}                    # lift
  - {t: 7.4, q: [50, 25, 40, -25, 90, 45]}                    # over the target
  - {t: 8.4, q: [50, 38, 52, -38, 90, 45], stop: true}        # lower onto it
  - {t: 9.0, q: [50, 38, 52, -38, 90, 10], hold: 0.3}         # release
  - {t: 10.3, q: [50, 25, 40, -25, 90, 10]}                   # back off
  - {t: 12.5, q: [0, 0, 0, 0, 0, 10]}                         # home
