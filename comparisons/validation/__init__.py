"""Validation: the model held against physical crash tests. Test data in (testdata, nhtsa),
processed as the field processes it (processing), the model run at the test's mass and
speed and compared channel by channel (validate)."""
