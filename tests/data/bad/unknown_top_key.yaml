name: x
colour: red
