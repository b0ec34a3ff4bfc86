# Camera drivers (OpenCV VideoCapture) and the simulated camera device.
target_sources(metabench_drivers PRIVATE
)
