domain: {width: 400, height: 400}
channel:
  snb_width: 20
