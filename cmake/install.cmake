# The CMake package of the core library (docs/library.md): `cmake --install build --prefix P`
# installs libfewha.a, the public headers under P/include/fewha/ (included as "core/...",
# "kernels/...", "variants/...") and P/lib/cmake/fewha/, so that a consumer writes
#   find_package(fewha 1.0 REQUIRED)
#   target_link_libraries(app PRIVATE fewha::fewha)
# The build tree exports the same targets (build/fewhaTargets.cmake) for fewha_DIR=build.
include(CMakePackageConfigHelpers)
set(FEWHA_CMAKE_INSTALL_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/fewha)

install(TARGETS fewha EXPORT fewhaTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
# The headers of the library's own directories; core/source_dir.hpp belongs to the programs.
install(DIRECTORY ${PROJECT_SOURCE_DIR}/core ${PROJECT_SOURCE_DIR}/kernels
                  ${PROJECT_SOURCE_DIR}/variants
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/fewha
        FILES_MATCHING PATTERN "*.hpp" PATTERN "source_dir.hpp" EXCLUDE)
install(FILES ${PROJECT_SOURCE_DIR}/roofline/kernel_costs.hpp
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/fewha/roofline)
install(EXPORT fewhaTargets NAMESPACE fewha:: DESTINATION ${FEWHA_CMAKE_INSTALL_DIR})
export(EXPORT fewhaTargets NAMESPACE fewha:: FILE ${PROJECT_BINARY_DIR}/fewhaTargets.cmake)

configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/fewhaConfig.cmake.in
                              ${PROJECT_BINARY_DIR}/fewhaConfig.cmake
                              INSTALL_DESTINATION ${FEWHA_CMAKE_INSTALL_DIR})
# 1.x consumers accept any 1.y >= the version they ask for.
write_basic_package_version_file(${PROJECT_BINARY_DIR}/fewhaConfigVersion.cmake
                                 VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${PROJECT_BINARY_DIR}/fewhaConfig.cmake ${PROJECT_BINARY_DIR}/fewhaConfigVersion.cmake
        DESTINATION ${FEWHA_CMAKE_INSTALL_DIR})
