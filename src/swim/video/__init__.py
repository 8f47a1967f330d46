"""Human-video inputs: EPIC-KITCHENS-100 annotations and frame folders, plain video files (PyAV), clip sampling."""
