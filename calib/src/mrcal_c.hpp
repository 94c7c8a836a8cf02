// The one place that includes libmrcal's C header. Private to calib.
//
// mrcal.h (2.2) has no extern "C" guard of its own, so a bare #include from C++ would give its
// functions C++ linkage and the link would fail with undefined, name-mangled symbols.
#pragma once

extern "C" {
#include <mrcal/mrcal.h>
}
