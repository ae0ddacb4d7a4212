# cython: language_level=3
"""C-level entry points of Mehler's series on shared moment tables (see _kibble2d.pyx)."""

cdef Py_ssize_t table_size(int N) noexcept nogil
cdef int kibble_pair(const double* TA, const double* TB, const double* C, const double* K, int nmax, double tol,
                     double ps, double pse, double pt, double pte, double* M0, double* M1,
                     double* val, double* err) noexcept nogil
