# mrcal (Debian's libmrcal-dev) ships no CMake or pkg-config file; this makes the imported
# target mrcal::mrcal. mrcal.h has no extern "C" guard: include it through
# calib/src/mrcal_c.hpp, never directly.
find_path(MRCAL_INCLUDE_DIR NAMES mrcal/mrcal.h PATH_SUFFIXES include)
find_library(MRCAL_LIBRARY NAMES mrcal)
include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(mrcal REQUIRED_VARS MRCAL_LIBRARY MRCAL_INCLUDE_DIR)
if(mrcal_FOUND AND NOT TARGET mrcal::mrcal)
  add_library(mrcal::mrcal UNKNOWN IMPORTED)
  set_target_properties(mrcal::mrcal PROPERTIES
    IMPORTED_LOCATION "${MRCAL_LIBRARY}"
    INTERFACE_INCLUDE_DIRECTORIES "${MRCAL_INCLUDE_DIR}")
endif()
mark_as_advanced(MRCAL_INCLUDE_DIR MRCAL_LIBRARY)
