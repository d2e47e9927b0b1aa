# No concurrent design: task=design searches designs for the fixed command; task=control trains
# a controller on the model's one design.
name: none
