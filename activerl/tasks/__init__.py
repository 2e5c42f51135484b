"""Tasks: named environments with their offline data, rho-hat and reference returns."""
