"""Lab-test maths shared by the scenes: loading rule, measurements on curves, failure pictures."""
