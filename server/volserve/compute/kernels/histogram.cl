// Histogram of a scalar volume with numpy.histogram's bins (floor((v - lo)*bins/(hi - lo)) corrected against the edges lo + i*step), top value in the last bin.
//
// Build defines: VALUE_T (voxel type: uchar, ushort, short, float), REAL (float or double: the arithmetic of
// the bin index, mirrored exactly by compute/oracles.py so counts can be compared exactly), USE_FP64 when REAL
// is double. Values outside [lo, hi] (and NaN) are not counted.
#ifdef USE_FP64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#endif

__kernel void histogram(__global const VALUE_T *data, const ulong n,
                        const REAL lo, const REAL hi, const REAL scale, const REAL step, const uint bins,
                        __global uint *partials,      // (number of work-groups, bins): merged on the host
                        __local uint *local_hist)     // bins
{
    const uint lid = get_local_id(0);
    const uint lsize = get_local_size(0);
    for (uint b = lid; b < bins; b += lsize)
        local_hist[b] = 0u;
    barrier(CLK_LOCAL_MEM_FENCE);

    // Grid-stride loop: a fixed, small number of work-groups keeps the partials array small whatever n is.
    const ulong stride = get_global_size(0);
    for (ulong i = get_global_id(0); i < n; i += stride) {
        const REAL v = (REAL)data[i];
        if (v >= lo && v <= hi) {  // false for NaN too
            uint b = min((uint)floor((v - lo) * scale), bins - 1u);  // v == hi lands in the last bin
            // The product rounds: a value on an edge (e.g. 0 in [-499, 499]) can land one bin low
            // or high. Correct against the edges lo + i*step exactly as numpy.histogram does.
            if (step > (REAL)0) {  // lo == hi: everything is in bin 0
                if (b > 0u && v < lo + (REAL)b * step) b -= 1u;
                else if (b + 1u < bins && v >= lo + (REAL)(b + 1u) * step) b += 1u;
            }
            atomic_inc(&local_hist[b]);
        }
    }
    barrier(CLK_LOCAL_MEM_FENCE);

    __global uint *row = partials + (size_t)get_group_id(0) * bins;
    for (uint b = lid; b < bins; b += lsize)
        row[b] = local_hist[b];
}
