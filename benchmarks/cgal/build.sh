#!/bin/sh
# Build the CGAL peer benchmark (CGAL is a benchmark peer only, never a
# dependency of gdmesh).  Needs: g++ and `apt-get install libcgal-dev`
# (CGAL 5.x is header-only; tested with 5.5.1 on Debian 12).
#
# Links: this program needs no library beyond libstdc++ -- its exact kernel is
# CGAL's own MP_Float.  -lgmp -lmpfr are kept because CGAL's headers switch
# to GMP types when they find gmp.h and some variants (e.g. an EK of Gmpq)
# need them; with Debian's --as-needed linking they cost nothing otherwise.
set -eu
cd "$(dirname "$0")"
if [ ! -f /usr/include/CGAL/Apollonius_graph_2.h ] && [ -z "${CGAL_INCLUDE:-}" ]; then
    echo "build.sh: CGAL headers not found; run: apt-get install -y libcgal-dev" >&2
    echo "          (or set CGAL_INCLUDE=/path/to/cgal/include)" >&2
    exit 2
fi
${CXX:-g++} -O2 -DNDEBUG -std=c++17 ${CGAL_INCLUDE:+-I"$CGAL_INCLUDE"} \
    apollonius.cpp -o apollonius -lgmp -lmpfr
echo "built $(pwd)/apollonius" >&2
