// Sturm-sequence real root isolation; see hybridmap/solvers/sturm.h.
#include "hybridmap/solvers/sturm.h"

#include <algorithm>
#include <cmath>

namespace hybridmap {
namespace {

constexpr int kN = kSturmMaxDegree + 1;

double Horner(const double* c, int degree, double x) {
  double v = c[degree];
  for (int i = degree - 1; i >= 0; --i) v = v * x + c[i];
  return v;
}

// Value and derivative.
void Horner2(const double* c, int degree, double x, double* v, double* dv) {
  double p = c[degree], d = 0.0;
  for (int i = degree - 1; i >= 0; --i) {
    d = d * x + p;
    p = p * x + c[i];
  }
  *v = p;
  *dv = d;
}

struct Chain {
  double c[kN][kN];
  int degree[kN];
  int size = 0;

  int SignChanges(double x) const {
    int changes = 0;
    double last = 0.0;
    for (int k = 0; k < size; ++k) {
      const double v = Horner(c[k], degree[k], x);
      if (v == 0.0) continue;
      if (last != 0.0 && (v > 0.0) != (last > 0.0)) ++changes;
      last = v;
    }
    return changes;
  }
  // At +infinity (sign = 1) or -infinity (sign = -1): the leading terms.
  int SignChangesAtInfinity(int sign) const {
    int changes = 0;
    double last = 0.0;
    for (int k = 0; k < size; ++k) {
      double v = c[k][degree[k]];
      if (sign < 0 && degree[k] % 2 == 1) v = -v;
      if (last != 0.0 && (v > 0.0) != (last > 0.0)) ++changes;
      last = v;
    }
    return changes;
  }
};

// Scales c[0..degree] so that its largest magnitude is 1 (signs kept).
void Normalize(double* c, int degree) {
  double m = 0.0;
  for (int i = 0; i <= degree; ++i) m = std::max(m, std::abs(c[i]));
  if (m > 0.0)
    for (int i = 0; i <= degree; ++i) c[i] /= m;
}

void BuildChain(const double* p, int n, Chain* chain) {
  std::copy(p, p + n + 1, chain->c[0]);
  chain->degree[0] = n;
  for (int i = 1; i <= n; ++i) chain->c[1][i - 1] = i * p[i];
  chain->degree[1] = n - 1;
  Normalize(chain->c[1], n - 1);
  chain->size = 2;
  while (chain->degree[chain->size - 1] > 0) {
    const int k = chain->size;
    const double* a = chain->c[k - 2];
    const double* b = chain->c[k - 1];
    const int da = chain->degree[k - 2], db = chain->degree[k - 1];
    double r[kN];
    std::copy(a, a + da + 1, r);
    for (int i = da; i >= db; --i) {
      const double q = r[i] / b[db];
      for (int j = 0; j <= db; ++j) r[i - db + j] -= q * b[j];
      r[i] = 0.0;
    }
    // Remainder of degree < db; coefficients at rounding level are zero (the
    // inputs are scaled to a largest magnitude of 1).
    int dr = db - 1;
    while (dr >= 0 && std::abs(r[dr]) <= 1e-13) --dr;
    if (dr < 0) break;  // p has multiple roots; the chain ends with their gcd
    for (int i = 0; i <= dr; ++i) chain->c[k][i] = -r[i];
    chain->degree[k] = dr;
    Normalize(chain->c[k], dr);
    chain->size = k + 1;
  }
}

// The single root of p in (lo, hi]: Newton steps inside the bracket.
double Refine(const double* p, int n, double lo, double hi) {
  double flo = Horner(p, n, lo);
  const double fhi = Horner(p, n, hi);
  if (fhi == 0.0) return hi;
  if ((flo > 0.0) == (fhi > 0.0)) {
    // Even multiplicity: no sign change; the point of smallest |p| on a
    // 16-point grid (rare: a double root is ill-posed in floating point).
    double best = 0.5 * (lo + hi), fbest = std::abs(Horner(p, n, best));
    for (int i = 1; i < 16; ++i) {
      const double x = lo + (hi - lo) * i / 16.0;
      const double f = std::abs(Horner(p, n, x));
      if (f < fbest) {
        best = x;
        fbest = f;
      }
    }
    return best;
  }
  // Newton with bisection whenever the step leaves the bracket or would not
  // shrink the error faster than bisection (far from the root a degree-n
  // Newton step only shrinks x by (n - 1) / n).
  double x = 0.5 * (lo + hi);
  double step_old = hi - lo, step = step_old;
  double f, df;
  Horner2(p, n, x, &f, &df);
  for (int it = 0; it < 100; ++it) {
    if (f == 0.0) return x;
    if ((f > 0.0) == (flo > 0.0)) {
      lo = x;
      flo = f;
    } else {
      hi = x;
    }
    const bool outside = ((x - hi) * df - f) * ((x - lo) * df - f) > 0.0;
    if (outside || std::abs(2.0 * f) > std::abs(step_old * df)) {
      step_old = step;
      step = 0.5 * (hi - lo);
      x = lo + step;
    } else {
      step_old = step;
      step = f / df;
      x -= step;
    }
    if (std::abs(step) <= 1e-15 * std::max(1.0, std::abs(x))) return x;
    Horner2(p, n, x, &f, &df);
  }
  return x;
}

}  // namespace

int RealRootsSturm(const double* coeffs, int degree, double* roots) {
  if (degree < 1 || degree > kSturmMaxDegree) return 0;
  double p[kN];
  double m = 0.0;
  for (int i = 0; i <= degree; ++i) {
    if (!std::isfinite(coeffs[i])) return 0;
    m = std::max(m, std::abs(coeffs[i]));
  }
  if (!(m > 0.0)) return 0;
  int n = degree;
  while (n > 0 && std::abs(coeffs[n]) <= 1e-14 * m) --n;
  if (n < 1) return 0;
  for (int i = 0; i <= n; ++i) p[i] = coeffs[i] / coeffs[n];  // monic
  // Fujiwara's bound: every root has |x| < bound.
  double bound = std::pow(std::abs(p[0]) / 2.0, 1.0 / n);
  for (int k = 1; k < n; ++k) bound = std::max(bound, std::pow(std::abs(p[n - k]), 1.0 / k));
  bound *= 2.0;
  if (!(bound > 0.0)) bound = 1.0;
  Normalize(p, n);
  Chain chain;
  BuildChain(p, n, &chain);
  struct Interval {
    double lo, hi;
    int vlo, vhi, depth;
  };
  Interval stack[4 * kN + 64];
  int top = 0;
  stack[top++] = {-bound, bound, chain.SignChangesAtInfinity(-1), chain.SignChangesAtInfinity(1),
                  0};
  int num_roots = 0;
  while (top > 0 && num_roots < n) {
    const Interval iv = stack[--top];
    const int count = iv.vlo - iv.vhi;
    if (count <= 0) continue;
    const double width = iv.hi - iv.lo;
    if (count == 1) {
      roots[num_roots++] = Refine(p, n, iv.lo, iv.hi);
      continue;
    }
    if (iv.depth >= 80 || width <= 1e-14 * std::max(1.0, std::abs(iv.lo))) {
      roots[num_roots++] = 0.5 * (iv.lo + iv.hi);  // a cluster: one representative
      continue;
    }
    const double mid = 0.5 * (iv.lo + iv.hi);
    const int vmid = chain.SignChanges(mid);
    if (top + 2 > static_cast<int>(sizeof(stack) / sizeof(stack[0]))) break;
    stack[top++] = {mid, iv.hi, vmid, iv.vhi, iv.depth + 1};
    stack[top++] = {iv.lo, mid, iv.vlo, vmid, iv.depth + 1};
  }
  std::sort(roots, roots + num_roots);
  return num_roots;
}

}  // namespace hybridmap
