# Each named terrain's task: the default start, heading and goal of a run that names none, and a
# one-line description. Read by bipednav_cli/terrain/manifest.py; x, y in metres on the
# 20 m x 20 m map centred on the origin, heading in degrees counter-clockwise from +x.
# Provenance of the values: terrains/README.md, "Tasks".
terrains:
  N17E102:
    description: "SRTM N17E102 as the paper renders it: one elongated ridge"
    start: [-5.0, -6.0]
    heading_deg: 45
    goal: [6.0, 6.0]
  N24W102:
    description: "SRTM N24W102 as the paper renders it: gradual, fewer abrupt changes"
    start: [1.5, -7.5]  # the research code's (-5, -9) is cut off from the goal on our grid (terrains/README.md)
    heading_deg: 67  # towards the goal, atan2(3 + 7.5, 6 - 1.5) = 66.8 deg, rounded
    goal: [6.0, 3.0]
  N37W112:
    description: "SRTM rendering shipped as N37W112 (the research code's N37W111.png): numerous standalone hills"
    start: [-5.0, -6.0]
    heading_deg: 45
    goal: [6.0, 6.0]
  hills:
    description: "synthetic, seed 0: many standalone hills"
    start: [-5.0, -6.0]
    heading_deg: 45
    goal: [6.0, 6.0]
  rolling:
    description: "synthetic, seed 0: gradual, few abrupt changes"
    start: [-5.0, -6.0]
    heading_deg: 45
    goal: [6.0, 6.0]
  ridge:
    description: "synthetic, seed 0: one elongated ridge"
    start: [-5.0, -6.0]
    heading_deg: 45
    goal: [6.0, 6.0]
