#!/usr/bin/python3
"""Writes the seed corpora for the fuzz targets, one folder per target.

Usage: make_seeds.py OUT_DIR [SHARED_DATA_DIR]

Small files written here byte by byte (NIfTI, MetaImage, NRRD; DICOM through pydicom), the
built-in scenarios, the DICOM test files of the python3-pydicom package and, when the shared
data folder is given and present, its files under 100 KB. VDB seeds come from fuzz_seeds.
"""
import gzip
import os
import shutil
import struct
import sys
import zlib

MAX_SEED = 100 * 1024
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
PYDICOM_FILES = "/usr/lib/python3/dist-packages/pydicom/data/test_files"


def write(path, data):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as f:
        f.write(data)


def ramp(n, fmt, big_endian=False, scale=1):
    order = ">" if big_endian else "<"
    return b"".join(struct.pack(order + fmt, (i * scale) % 100) for i in range(n))


def nifti(dims, datatype, bitpix, fmt, big_endian=False, qform=0, sform=1, slope=0.0):
    """A single-file NIfTI-1 (.nii): 348-byte header, empty extension flag, voxels."""
    o = ">" if big_endian else "<"
    h = bytearray(352)
    struct.pack_into(o + "i", h, 0, 348)
    struct.pack_into(o + "8h", h, 40, 3, dims[0], dims[1], dims[2], 1, 1, 1, 1)
    struct.pack_into(o + "hh", h, 70, datatype, bitpix)
    struct.pack_into(o + "8f", h, 76, 1, 1.5, 2.0, 2.5, 1, 1, 1, 1)
    struct.pack_into(o + "f", h, 108, 352.0)
    struct.pack_into(o + "ff", h, 112, slope, 0.0)
    h[123] = 2
    struct.pack_into(o + "hh", h, 252, qform, sform)
    struct.pack_into(o + "6f", h, 256, 0.0, 0.0, 1.0, -3.0, 4.0, 5.0)
    struct.pack_into(o + "12f", h, 280, 1.5, 0, 0, -3, 0, 2, 0, 4, 0, 0, 2.5, 5)
    h[344:348] = b"n+1\0"
    n = dims[0] * dims[1] * dims[2]
    return bytes(h) + ramp(n, fmt, big_endian)


def metaimage(dims, compressed=False, matrix="1 0 0 0 1 0 0 0 1"):
    data = ramp(dims[0] * dims[1] * dims[2], "h")
    extra = ""
    if compressed:
        data = zlib.compress(data)
        extra = "CompressedData = True\nCompressedDataSize = %d\n" % len(data)
    header = (
        "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n"
        + extra
        + "TransformMatrix = %s\nOffset = -1 2.5 3\nElementSpacing = 0.5 0.75 2\n"
        "DimSize = %d %d %d\nAnatomicalOrientation = RAI\nElementType = MET_SHORT\n"
        "ElementDataFile = LOCAL\n" % (matrix, dims[0], dims[1], dims[2])
    )
    return header.encode() + data


def nrrd(dims, encoding="raw", space="left-posterior-superior"):
    data = ramp(dims[0] * dims[1] * dims[2], "h")
    if encoding == "gzip":
        data = gzip.compress(data)
    elif encoding == "ascii":
        data = " ".join(str(v % 100) for v in range(dims[0] * dims[1] * dims[2])).encode()
    header = (
        "NRRD0004\n# seed\ntype: short\ndimension: 3\nspace: %s\nsizes: %d %d %d\n"
        "space directions: (0.5,0,0) (0,0.75,0) (0,0,2)\nkinds: domain domain domain\n"
        "endian: little\nencoding: %s\nspace origin: (-1,2.5,3)\n\n"
        % (space, dims[0], dims[1], dims[2], encoding)
    )
    return header.encode() + data


def dicom_slice(z, series="1.2.826.0.1.3680043.2.1125.1", rows=4, cols=5):
    """A small uncompressed CT slice, or None when pydicom is not installed."""
    try:
        from pydicom.dataset import FileDataset, FileMetaDataset
        from pydicom.uid import ExplicitVRLittleEndian
    except ImportError:
        return None
    import io

    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = "1.2.840.10008.5.1.4.1.1.2"
    meta.MediaStorageSOPInstanceUID = series + ".%d" % (z + 1)
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = FileDataset(None, {}, file_meta=meta, preamble=b"\0" * 128)
    ds.SOPClassUID = meta.MediaStorageSOPClassUID
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.Modality = "CT"
    ds.SeriesInstanceUID = series
    ds.StudyInstanceUID = series + ".0"
    ds.ImagePositionPatient = [-1.0, 2.5, 3.0 + 2.0 * z]
    ds.ImageOrientationPatient = [1, 0, 0, 0, 1, 0]
    ds.PixelSpacing = [0.75, 0.5]
    ds.SliceThickness = 2.0
    ds.Rows, ds.Columns = rows, cols
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.BitsAllocated, ds.BitsStored, ds.HighBit = 16, 16, 15
    ds.PixelRepresentation = 1
    ds.RescaleSlope, ds.RescaleIntercept = 1, -1024
    ds.PixelData = ramp(rows * cols, "h", scale=z + 1)
    ds.is_little_endian, ds.is_implicit_VR = True, False
    buf = io.BytesIO()
    ds.save_as(buf, write_like_original=False)
    return buf.getvalue()


def copy_small(src_dir, names, out_dir):
    for name in names:
        src = os.path.join(src_dir, name)
        if os.path.isfile(src) and os.path.getsize(src) <= MAX_SEED:
            os.makedirs(out_dir, exist_ok=True)
            shutil.copy(src, os.path.join(out_dir, name.replace("/", "_")))


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    out = sys.argv[1]
    shared = sys.argv[2] if len(sys.argv) > 2 else ""
    d = lambda target, name: os.path.join(out, target, name)

    write(d("nifti", "int16_sform.nii"), nifti((4, 3, 2), 4, 16, "h"))
    write(d("nifti", "int16_qform_be.nii"), nifti((4, 3, 2), 4, 16, "h", True, 1, 0))
    write(d("nifti", "uint8_slope.nii"), nifti((3, 3, 3), 2, 8, "B", slope=2.0))
    write(d("nifti", "float32_pixdim.nii"), nifti((2, 3, 4), 16, 32, "f", qform=0, sform=0))
    write(d("metaimage", "local.mha"), metaimage((4, 3, 2)))
    write(d("metaimage", "compressed.mha"), metaimage((4, 3, 2), compressed=True))
    write(d("metaimage", "sheared.mha"), metaimage((3, 3, 3), matrix="1 0 0 0.2 1 0 0 0 1"))
    write(d("nrrd", "raw.nrrd"), nrrd((4, 3, 2)))
    write(d("nrrd", "gzip.nrrd"), nrrd((4, 3, 2), "gzip"))
    write(d("nrrd", "ascii.nrrd"), nrrd((3, 3, 2), "ascii", "right-anterior-superior"))

    slices = [dicom_slice(z) for z in range(3)]
    if slices[0] is not None:
        write(d("dicom", "ct_slice.dcm"), slices[0])
        sep = b"--incise-slice--"
        write(d("dicom_series", "three.bin"), sep.join(slices))
        write(d("dicom_series", "two_series.bin"),
              sep.join(slices[:2] + [dicom_slice(0, "1.2.826.0.1.3680043.2.1125.2")]))
        write(d("dicom_series", "uneven.bin"), sep.join([slices[0], slices[2], dicom_slice(5)]))
    if os.path.isdir(PYDICOM_FILES):
        copy_small(PYDICOM_FILES, sorted(f for f in os.listdir(PYDICOM_FILES)
                                         if f.endswith(".dcm")), os.path.join(out, "dicom"))

    scenarios = os.path.join(ROOT, "assets", "scenarios")
    copy_small(scenarios, sorted(os.listdir(scenarios)), os.path.join(out, "scenario"))

    if shared and os.path.isdir(shared):
        copy_small(shared, ["mri-tiny-nibabel/anatomical.nii"], os.path.join(out, "nifti"))
        copy_small(shared, ["mri-head-vtk-headmr/HeadMRVolume.mhd",
                            "ct-chest-lidc-vtkjs/LIDC2.mhd"], os.path.join(out, "metaimage"))
        copy_small(shared, ["ct-head-vtk-headsq/quarter.nhdr"], os.path.join(out, "nrrd"))
        copy_small(shared, ["dicom-single-slices/mr_knee_ge_512.dcm"], os.path.join(out, "dicom"))


if __name__ == "__main__":
    main()
