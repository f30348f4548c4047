# json/: strict reading of JSON written by people (errors name the JSON path, unknown keys are errors) and the
# gains codec. Depends on core and nlohmann-json only.
add_library(encircle_json STATIC json_read.cpp gains_json.cpp)
target_link_libraries(encircle_json PUBLIC encircle_core nlohmann_json::nlohmann_json)
