def pytest_configure(config):
    config.addinivalue_line("markers", "ray: starts a real local Ray (a few seconds)")
