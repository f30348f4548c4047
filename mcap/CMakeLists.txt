# mcap/: the MCAP container format (docs/mcap.md), written from its specification: records, chunks (uncompressed
# or zstd), message and chunk indexes, the summary with statistics, CRCs; and read back, the chunk index followed.
# No I/O beyond the one file it writes or reads.
find_library(ZSTD_LIBRARY zstd REQUIRED)
find_path(ZSTD_INCLUDE_DIR zstd.h REQUIRED)
find_package(ZLIB REQUIRED)  # its crc32()
add_library(encircle_mcap STATIC mcap_writer.cpp mcap_reader.cpp)
target_include_directories(encircle_mcap PUBLIC ${PROJECT_SOURCE_DIR} PRIVATE ${ZSTD_INCLUDE_DIR})
target_link_libraries(encircle_mcap PRIVATE ${ZSTD_LIBRARY} ZLIB::ZLIB Boost::headers)
