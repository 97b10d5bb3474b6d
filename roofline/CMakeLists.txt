# Programs of the roofline and MVM comparison. Library code of roofline/ (the FLOP/byte
# model) is in the fewha and fewha_roofline libraries; each roofline/tools/<name>.cpp is one program.
file(GLOB FEWHA_ROOFLINE_TOOLS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tools/*.cpp)
foreach(src ${FEWHA_ROOFLINE_TOOLS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE fewha_sim)
endforeach()
