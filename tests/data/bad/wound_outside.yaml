wound: {x: 110, y: 60}
