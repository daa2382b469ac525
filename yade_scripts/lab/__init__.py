"""What the lab-test scenes share: their inputs and outputs, and the confined sides."""
