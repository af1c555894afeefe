// A cheaper argument for small 1-D numpy arrays: Array<T, N> (T double or bool, const for an
// input; N the length, -1 any).
//
// nanobind's ndarray caster imports through DLPack (a capsule, the framework found from the
// type's __module__, the shape checked through strings): about 2 µs per argument on the
// project's VM, more than the one-sample FBG math itself. A plain numpy.ndarray of the right
// dtype (the builtin float64 or bool descriptor), 1-D, C-contiguous, aligned (and writeable
// for a non-const T) is read here straight from numpy's array struct (its documented ABI
// fields); anything else but a bool array (refused: True is not 1.0 here) goes through
// nanobind's caster unchanged.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstddef>
#include <type_traits>

namespace sheris {
namespace fast_array {

// The leading fields of numpy's PyArrayObject_fields (numpy/ndarraytypes.h), the same in
// numpy 1.x and 2.x.
struct NumpyArrayHead {
  PyObject_HEAD
  char* data;
  int nd;
  Py_ssize_t* dimensions;
  Py_ssize_t* strides;
  PyObject* base;
  PyObject* descr;
  int flags;
};
constexpr int kCContiguous = 0x0001, kAligned = 0x0100, kWriteable = 0x0400;

// numpy.ndarray and the builtin float64 and bool descriptors, found once (init()).
struct Types {
  PyTypeObject* ndarray = nullptr;
  PyObject* float64 = nullptr;
  PyObject* boolean = nullptr;
};
inline Types& types() {
  static Types t;
  return t;
}
// Called once at module import; without it every argument takes nanobind's path.
inline void init() {
  namespace nb = nanobind;
  nb::module_ np = nb::module_::import_("numpy");
  Types& t = types();
  t.ndarray = reinterpret_cast<PyTypeObject*>(nb::object(np.attr("ndarray")).release().ptr());
  t.float64 = np.attr("dtype")("float64").release().ptr();
  t.boolean = np.attr("dtype")("bool").release().ptr();
}

// The data of o if it is such an array of n elements (n < 0: any), else nullptr.
inline void* direct(PyObject* o, PyObject* descr, bool writeable, Py_ssize_t n,
                    std::size_t* size) noexcept {
  const Types& t = types();
  if (t.ndarray == nullptr || Py_TYPE(o) != t.ndarray) return nullptr;
  const auto* a = reinterpret_cast<const NumpyArrayHead*>(o);
  const int need = kCContiguous | kAligned | (writeable ? kWriteable : 0);
  if (a->descr != descr || a->nd != 1 || (a->flags & need) != need) return nullptr;
  if (n >= 0 && a->dimensions[0] != n) return nullptr;
  *size = static_cast<std::size_t>(a->dimensions[0]);
  return a->data;
}

}  // namespace fast_array

template <typename T, int N = -1>
struct Array {
  T* ptr = nullptr;
  std::size_t n = 0;
  T* data() const { return ptr; }
  std::size_t shape(std::size_t) const { return n; }
};

}  // namespace sheris

namespace nanobind {
namespace detail {

template <typename T, int N>
struct type_caster<sheris::Array<T, N>> {
  using Scalar = std::remove_const_t<T>;
  static_assert(std::is_same_v<Scalar, double> || std::is_same_v<Scalar, bool>);
  using Slow = std::conditional_t<
      N < 0, ndarray<T, numpy, ndim<1>, c_contig, device::cpu>,
      ndarray<T, numpy, shape<N>, c_contig, device::cpu>>;
  using Fast = sheris::Array<T, N>;
  NB_TYPE_CASTER(Fast, make_caster<Slow>::Name)
  make_caster<Slow> slow;  // holds a converted array for the call

  bool from_python(handle src, uint32_t flags, cleanup_list* cleanup) noexcept {
    const auto& t = sheris::fast_array::types();
    // a bool array is not numbers (nanobind's conversion would read True as 1.0): refused, so
    // the caller's checked path names the field
    if (std::is_same_v<Scalar, double> && t.ndarray != nullptr && Py_TYPE(src.ptr()) == t.ndarray &&
        reinterpret_cast<const sheris::fast_array::NumpyArrayHead*>(src.ptr())->descr == t.boolean)
      return false;
    void* p = sheris::fast_array::direct(src.ptr(),
                                         std::is_same_v<Scalar, double> ? t.float64 : t.boolean,
                                         !std::is_const_v<T>, N, &value.n);
    if (p != nullptr) {
      value.ptr = static_cast<T*>(p);
      return true;
    }
    if (!slow.from_python(src, flags, cleanup)) return false;
    value.ptr = slow.value.data();
    value.n = slow.value.shape(0);
    return true;
  }
};

}  // namespace detail
}  // namespace nanobind
