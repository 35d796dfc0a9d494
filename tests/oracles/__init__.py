"""Reference implementations (numpy) of the native kernels, used only by the tests."""
