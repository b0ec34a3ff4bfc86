# Transports and hardware drivers (serial, Modbus, HID). Options: METABENCH_WITH_SERIAL/_MODBUS/_HID.
target_sources(metabench_drivers PRIVATE
)
