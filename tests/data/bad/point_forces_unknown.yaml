substrate:
  point_forces: spline
