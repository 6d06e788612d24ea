signal:
  Dü: 200
