# An animatronic eyelid and brow: velocities are pinned at a few waypoints with `v`,
# e.g. to pass through the middle of a blink at a chosen speed. `null` keeps the
# Catmull-Rom tangent for that joint.
rate_hz: 100
units: deg
joints:
  - name: lid
    id: 11
    limits: {min: -5, max: 80, velocity: 400, acceleration: 4000}
  - name: brow
    id: 12
    limits: {min: -30, max: 30, acceleration: 1000}
waypoints:
  - {t: 0.0, q: [0, 0], v: [0, 0]}
  - {t: 0.4, q: [40, 10], v: [250, null]}     # lid falls fast through the middle
  - {t: 0.6, q: [75, 15], v: [0, null]}       # closed, momentarily still
  - {t: 1.0, q: [40, 5], v: {lid: -200}}      # brow keeps its tangent
  - {t: 1.6, q: [0, 0], v: [0, 0]}
