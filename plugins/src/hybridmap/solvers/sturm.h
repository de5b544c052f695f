// Real roots of a univariate polynomial of low degree by Sturm sequences:
// the number of sign changes of the chain p, p', -rem(p, p'), ... at a and b
// differs by the number of distinct real roots in (a, b]. Roots are isolated by
// bisection of a root bound interval and then refined by Newton steps kept
// inside the bracket (bisection when a step leaves it). Used by the minimal
// P4Pf solver for its degree-8 resultant; SolveRealPolynomialRoots (p3p.h)
// stays the closed-form path up to degree 4.
#pragma once

namespace hybridmap {

// Maximal degree accepted by RealRootsSturm.
constexpr int kSturmMaxDegree = 16;

// Real roots of c[0] + c[1] x + ... + c[degree] x^degree, ascending, written
// to roots[0 .. return value). Leading coefficients below 1e-14 of the largest
// one are dropped (a root at infinity). Multiple roots are returned once;
// non-finite coefficients or degree < 1 after trimming give 0. `roots` must
// hold `degree` values.
int RealRootsSturm(const double* c, int degree, double* roots);

}  // namespace hybridmap
