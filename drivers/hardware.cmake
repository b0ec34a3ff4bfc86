# Transports and hardware drivers (serial, Modbus, HID). Options: METABENCH_WITH_SERIAL/_MODBUS/_HID.
# Pure protocol modules and the serial drivers build always (without libserialport, serial ports open through
# termios); Modbus and HID glue and transports
# build when their library is enabled, and registry.cpp #ifs its entries on the same definitions.
target_sources(metabench_drivers PRIVATE
  transport/serial_port.cpp
  transport/line_reader.cpp
  transport/options.cpp
  motion/arrival.cpp
  mark10/mark10_protocol.cpp
  mark10/mark10_gauge.cpp
  imada/imada_protocol.cpp
  imada/imada_gauge.cpp
  zaber/zaber_protocol.cpp
  zaber/zaber_stage.cpp
  grbl/grbl_protocol.cpp
  grbl/grbl_stage.cpp
  oriental_az/az_protocol.cpp
  modbus_indicator/indicator_protocol.cpp
  phidget_bridge/phidget_protocol.cpp
  phidget_bridge/phidget_gauge.cpp
)
if(METABENCH_WITH_SERIAL)
  target_link_libraries(metabench_drivers PUBLIC PkgConfig::SERIALPORT)
  target_compile_definitions(metabench_drivers PUBLIC METABENCH_WITH_SERIAL)
endif()
if(METABENCH_WITH_MODBUS)
  target_sources(metabench_drivers PRIVATE
    transport/modbus_client.cpp
    oriental_az/az_stage.cpp
    modbus_indicator/indicator_gauge.cpp
  )
  target_link_libraries(metabench_drivers PUBLIC PkgConfig::MODBUS)
  target_compile_definitions(metabench_drivers PUBLIC METABENCH_WITH_MODBUS)
endif()
if(METABENCH_WITH_HID)
  target_sources(metabench_drivers PRIVATE transport/hid_channel.cpp)
  target_link_libraries(metabench_drivers PUBLIC PkgConfig::HIDAPI)
  target_compile_definitions(metabench_drivers PUBLIC METABENCH_WITH_HID)
endif()
